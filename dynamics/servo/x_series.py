"""The X series (protocol 2.0): XL330-M288-T and XM430-W350.

Figures from the ROBOTIS e-manual pages "XL330-M288-T" and "XM430-W350"
(emanual.robotis.com): stall torque and current at the rated voltage,
no-load speed, gear ratio, mass, size, resolution, the registers' units and
limits (Present PWM: 885 counts = 100 % duty; Present Velocity 0.229 rpm).
k_t and R are derived from the stall figures: k_t = τ_stall / I_stall,
R = V_rated / I_stall (output shaft, gear included). The BAM authors'
identified k_t and R for the XL330 (``dynamics.servo.bam``) come within 10 %
of the XL330's (0.39 N·m/A, 3.4–4.0 Ω).
"""

from __future__ import annotations

import numpy as np

from .spec import ServoSpec

_X_SERIES = dict(
    ticks_max=4095,  # e-manual: 0–4095 in position control mode
    centre_tick=2048,
    deg_per_tick=360 / 4096,  # e-manual: 0.088°
    rpm_per_speed_unit=0.229,  # e-manual: Present Velocity 0.229 rpm
    protocol=2,
    readings=("current", "pwm"),
    pwm_limit=885,  # e-manual: PWM Limit 885 = 100 %
)

XL330 = ServoSpec(
    name="XL330-M288",
    stall_torque_points=((5.0, 0.52),),  # e-manual: 0.52 N·m at 5.0 V
    voltage_range=(3.7, 6.0),  # e-manual operating voltage
    rated_voltage=5.0,
    gear_ratio=288.35,  # e-manual: 288.35:1
    no_load_speed=103 * 2 * np.pi / 60,  # e-manual: 103 rpm at 5.0 V
    mass_kg=0.018,  # e-manual: 18 g
    size_m=(0.020, 0.034, 0.026),  # e-manual: 20 × 34 × 26 mm
    stall_current=1.47,  # e-manual: 1.47 A at 5.0 V
    torque_constant=0.52 / 1.47,
    resistance=5.0 / 1.47,
    current_unit=0.001,  # e-manual: Present Current 1 mA
    current_limit=1750,  # e-manual: Current Limit 1750
    **_X_SERIES,
)

XM430 = ServoSpec(
    name="XM430-W350",
    stall_torque_points=((11.1, 3.8), (12.0, 4.1), (14.8, 4.8)),  # e-manual
    voltage_range=(10.0, 14.8),  # e-manual operating voltage
    gear_ratio=353.5,  # e-manual: 353.5:1
    no_load_speed=46 * 2 * np.pi / 60,  # e-manual: 46 rpm at 12 V
    mass_kg=0.082,  # e-manual: 82 g
    size_m=(0.0285, 0.0465, 0.034),  # e-manual: 28.5 × 46.5 × 34 mm
    stall_current=2.3,  # e-manual: 2.3 A at 12 V
    torque_constant=4.1 / 2.3,
    resistance=12.0 / 2.3,
    current_unit=0.00269,  # e-manual: Present Current 2.69 mA
    current_limit=1193,  # e-manual: Current Limit 1193
    **_X_SERIES,
)
