"""The AX series (protocol 1.0): the AX-18A at the paper's second joint.

Figures from the ROBOTIS e-manual, AX-18A page (emanual.robotis.com, "AX-18A":
specifications and control table). k_t and R are derived from the stall
figures: k_t = τ_stall / I_stall, R = V / I_stall (at the output shaft,
gear and its losses included).
"""

from __future__ import annotations

import numpy as np

from .spec import ServoSpec

AX18A = ServoSpec(
    name="AX-18A",
    ticks_max=1023,  # e-manual: 10-bit position, 0–1023
    centre_tick=512,  # e-manual: 512 is the 150° centre
    # 300° over 1024 ticks puts tick 512 exactly at the e-manual's 150° centre
    # (the e-manual and paper round this to 0.29°/tick).
    deg_per_tick=300 / 1024,
    stall_torque_points=((12.0, 1.8),),  # e-manual: 1.8 N·m at 12 V only
    voltage_range=(9.0, 12.0),  # e-manual operating voltage
    gear_ratio=254.0,  # e-manual: 254:1
    no_load_speed=97 * 2 * np.pi / 60,  # e-manual: 97 rpm at 12 V
    mass_kg=0.0559,  # e-manual: 55.9 g (AX-18F is 54.5 g)
    size_m=(0.032, 0.050, 0.040),  # e-manual: 32 × 50 × 40 mm
    rpm_per_speed_unit=0.111,  # e-manual: Present Speed unit about 0.111 rpm
    protocol=1,
    readings=("load",),  # Present Load (address 40); no current sensing
    stall_current=2.2,  # e-manual: 2.2 A at 12 V
    torque_constant=1.8 / 2.2,
    resistance=12.0 / 2.2,
)
