"""The FMU side of skyscale: export, the UAV FMU, import and co-simulation.

:func:`export_fmu` writes the online estimator as a standalone FMI 2.0 or
3.0 co-simulation FMU (C from the same CasADi step function that
:class:`estimator.OnlineEstimator` runs, wrapped by ``c/``);
:func:`export_uav_fmu` writes a quadrotor with its flight controller
(``c/model_uav.c``) through the same wrapper. Nothing here imports Drake.
"""

from __future__ import annotations

from .build import build_fmu
from .estimator_fmu import export_fmu
from .uav_fmu import UavParameters, export_uav_fmu

__all__ = ["UavParameters", "build_fmu", "export_fmu", "export_uav_fmu"]
