"""The FMU side of skyscale: export, the UAV FMU, import and co-simulation.

:func:`export_fmu` writes the online estimator as a standalone FMI 2.0 or
3.0 co-simulation FMU (C from the same CasADi step function that
:class:`estimator.OnlineEstimator` runs, wrapped by ``c/``). Nothing here
imports Drake.
"""

from __future__ import annotations

from .build import build_fmu
from .estimator_fmu import export_fmu

__all__ = ["build_fmu", "export_fmu"]
