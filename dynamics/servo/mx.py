"""The MX series: MX-28 (protocol 1.0), MX-64 and MX-106 (firmware 1.0 and 2.0).

Figures from the ROBOTIS e-manual pages "MX-28", "MX-64", "MX-106" (protocol
1.0 control tables) and "MX-64(2.0)", "MX-106(2.0)" (emanual.robotis.com):
stall torque and current, no-load speed, gear ratio, mass, size, resolution,
the registers' units. k_t and R are derived from the stall figures at 12 V:
k_t = τ_stall / I_stall, R = 12 V / I_stall (output shaft, gear included).

Protocol 1.0's MX-64/106 report Present Load and also Present Current
(address 68: I = 4.5 mA · (count − 2048)); firmware 2.0 reports Present
Current (3.36 mA per count), Present PWM (885 counts = 100 %) and Present
Velocity (0.229 rpm per count).
"""

from __future__ import annotations

import numpy as np

from .spec import ServoSpec

MX28 = ServoSpec(
    name="MX-28",
    ticks_max=4095,  # e-manual MX-28: 12-bit position, 0–4095
    centre_tick=2048,  # e-manual: 2048 is the middle (180°) position
    # e-manual: 360° over 4096 ticks; the paper rounds this to 0.088°/tick.
    deg_per_tick=360 / 4096,
    # e-manual MX-28 stall torque at 11.1, 12 and 14.8 V.
    stall_torque_points=((11.1, 2.3), (12.0, 2.5), (14.8, 3.1)),
    voltage_range=(10.0, 14.8),  # e-manual operating voltage
    gear_ratio=193.0,  # e-manual: 193:1
    no_load_speed=55 * 2 * np.pi / 60,  # e-manual: 55 rpm at 12 V
    mass_kg=0.072,  # e-manual: 72 g for MX-28T/R (77 g for AT/AR)
    size_m=(0.0356, 0.0506, 0.0355),  # e-manual: 35.6 × 50.6 × 35.5 mm
    rpm_per_speed_unit=0.114,  # e-manual: Present Speed unit 0.114 rpm
    protocol=1,
    readings=("load",),  # Present Load (address 40); the MX-28 senses no current
    stall_current=1.4,  # e-manual: 1.4 A at 12 V
    torque_constant=2.5 / 1.4,
    resistance=12.0 / 1.4,
)

# MX-64: e-manual stall torque 5.5 / 6.0 / 7.3 N·m at 11.1 / 12 / 14.8 V,
# stall current 4.1 A at 12 V, 63 rpm at 12 V, 200:1, 126 g, 40.2 × 61.1 × 41 mm
_MX64 = dict(
    ticks_max=4095,
    centre_tick=2048,
    deg_per_tick=360 / 4096,
    stall_torque_points=((11.1, 5.5), (12.0, 6.0), (14.8, 7.3)),
    voltage_range=(10.0, 14.8),
    gear_ratio=200.0,
    no_load_speed=63 * 2 * np.pi / 60,
    mass_kg=0.126,
    size_m=(0.0402, 0.0611, 0.041),
    stall_current=4.1,
    torque_constant=6.0 / 4.1,
    resistance=12.0 / 4.1,
)

# MX-106: e-manual stall torque 8.0 / 8.4 / 10.0 N·m at 11.1 / 12 / 14.8 V,
# stall current 5.2 A at 12 V, 45 rpm at 12 V, 225:1, 153 g, 40.2 × 65.1 × 46 mm
_MX106 = dict(
    ticks_max=4095,
    centre_tick=2048,
    deg_per_tick=360 / 4096,
    stall_torque_points=((11.1, 8.0), (12.0, 8.4), (14.8, 10.0)),
    voltage_range=(10.0, 14.8),
    gear_ratio=225.0,
    no_load_speed=45 * 2 * np.pi / 60,
    mass_kg=0.153,
    size_m=(0.0402, 0.0651, 0.046),
    stall_current=5.2,
    torque_constant=8.4 / 5.2,
    resistance=12.0 / 5.2,
)

# protocol 1.0: Present Load first, Present Current (address 68) as well
_PROTOCOL_1 = dict(
    protocol=1,
    rpm_per_speed_unit=0.114,  # e-manual: Present Speed 0.114 rpm
    readings=("load", "current"),
    current_unit=0.0045,  # e-manual: I = 4.5 mA · (CURRENT − 2048)
    current_zero=2048,
    current_limit=2047,
)

# firmware 2.0: Present Current, Present PWM, Present Velocity
_PROTOCOL_2 = dict(
    protocol=2,
    rpm_per_speed_unit=0.229,  # e-manual: Present Velocity 0.229 rpm
    readings=("current", "pwm"),
    current_unit=0.00336,  # e-manual: Present Current 3.36 mA
    pwm_limit=885,  # e-manual: PWM Limit 885 = 100 %
)

MX64 = ServoSpec(name="MX-64(1.0)", **_MX64, **_PROTOCOL_1)
MX106 = ServoSpec(name="MX-106(1.0)", **_MX106, **_PROTOCOL_1)
# e-manual: Current Limit 1941 (MX-64(2.0)), 2047 (MX-106(2.0))
MX64_2 = ServoSpec(name="MX-64(2.0)", **_MX64, **_PROTOCOL_2, current_limit=1941)
MX106_2 = ServoSpec(name="MX-106(2.0)", **_MX106, **_PROTOCOL_2, current_limit=2047)
