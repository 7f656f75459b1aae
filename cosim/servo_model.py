"""A Dynamixel servo as the simulator sees it: :class:`ServoModel`.

Per joint: the servo's position controller (MX-28 and the protocol 2.0
servos: PID on the position error in ticks; AX-18A: compliance margin/slope
with punch) computes a duty in register units (protocol 1.0: 0–1023, signed;
2.0: Present PWM counts, 885 = 100 %), limited by the torque (PWM) limit.
The motor turns that duty into torque, less back-EMF at speed; the gears add
Coulomb friction with stiction (:mod:`cosim.friction`), on the protocol 2.0
servos' defaults also growing with the torque they carry (the BAM authors'
M3, :mod:`dynamics.servo.bam`). The bus reads the encoder (quantised ticks)
and the servo's torque reading — Present Load (the controller's duty,
quantised to 1/1024, with the direction bit), Present Current (the motor's
current) or Present PWM (the duty) — at the read rate, at a random phase of
the control loop (the bus's timing jitter), after a latency, with noise.

Sign convention (an assumption that makes the paper's Listing 1 consistent):
Present Load reports the direction of the *external* load, opposite to the
torque the motor applies, so holding the arm up against gravity on the +x side
reads negative — the listing divides by −9.81 for that reason. The decoded
reading is therefore ``−duty/1024 · stall``: calibration direction −1.
Present Current and Present PWM follow the motor's own sense: direction +1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dynamics.servo import (
    AX18A,
    MX28,
    MX64_2,
    MX106_2,
    XL330,
    ServoCalibration,
    ServoSpec,
    bam_model,
)

from .exceptions import ScenarioError

#: Largest duty a protocol 1.0 controller can command [register units].
DUTY_MAX = 1023


@dataclass(frozen=True)
class ServoModel:
    """Every parameter of one simulated servo, with its source or assumption.

    Attributes:
        spec: Datasheet model (ticks, stall torque, gear ratio, no-load
            speed).
        controller: ``"pid"`` (MX-28) or ``"compliance"`` (AX-18A).
        p_gain, i_gain, d_gain: PID registers [register units] (MX-28
            e-manual defaults 32, 0, 0); duty = P/8 · e + I·1000/2048 · ∫e dt
            + D·4/1000 · de/dt with e in ticks (e-manual MX-28 gain
            conversions). Protocol 2.0 (Position P/I/D Gain, duty in PWM
            counts): P/256 · e, measured on the BAM XL330 logs (the Present
            PWM per tick of error is P/256 at P = 100–800, half the
            e-manual's K_PP = P/128 in its own units), and the I and D terms
            by the e-manual's K_PI = I/65536 and K_PD = D/16 per ms with the
            same factor ½ (assumed).
        compliance_margin: AX-18A dead band [ticks] (e-manual default 1).
        compliance_slope: AX-18A ramp length [ticks] (e-manual default 32).
        punch: AX-18A minimum duty outside the margin [register units]
            (e-manual default 32).
        torque_limit: Duty limit [register units]; ``None`` (default): the
            full duty, 1023 (protocol 1.0) or the spec's PWM limit (885 on
            protocol 2.0, the e-manual's PWM Limit default).
        reading: The torque reading the bus reads (``"load"``, ``"current"``
            or ``"pwm"``; ``None``: the spec's first, :attr:`ServoSpec.reading`).
        torque_gain: Output torque per duty, in datasheet stall torques per
            full duty. Tuned so that the paper's Table I is reproduced (it
            plays the part of the paper's correction factor: the load register
            under-reports the torque the servo delivers).
        coulomb: Gear Coulomb friction at the output [N·m] (public fits of
            Dynamixel-class servos: 0.02–0.09 N·m).
        stiction: Break-away friction [N·m], ≥ coulomb (assumed 1.3 ×).
        load_friction: Growth of both with the gearbox's torque [-], as the
            BAM authors' M3 defines it (their ``load_friction_base``): each
            step the Coulomb and break-away friction are ``coulomb`` and
            ``stiction`` plus ``load_friction · |τ_external − τ_motor|``
            (τ_external every torque on the joint but the motor's and the
            friction). A calibration sees about twice it: for a joint moving
            slowly τ_external ≈ −τ_motor.
        viscous: Viscous friction [N·m·s/rad] (assumed).
        rotor_inertia: Motor rotor inertia reflected at the output [kg·m²]:
            ``spec.gear_ratio² · J_rotor``, the rotor turning gear-ratio times
            faster than the joint (J_rotor assumed: ROBOTIS publishes none).
        no_load_speed: Speed at which back-EMF takes the torque to zero
            [rad/s]; ``None`` (default): ``voltage / k_t`` for a servo read
            by its current or PWM (the DC motor that decodes those readings:
            the datasheet's no-load speed is lower by the gears' friction),
            else the datasheet value at 12 V scaled by ``voltage / 12`` (a
            DC motor's no-load speed is proportional to its supply, as its
            stall torque is, so the back-EMF per speed stays the
            datasheet's).
        voltage: Supply [V].
        load_offset: What the torque reading reads at zero duty [register
            units, the motor's sense] (tuned: the zero that the paper's arm
            compensation and correction factors imply for its servos).
        load_noise: Std of the torque reading [register units].
        latency: Age of a reading when it reaches the bus [s].
        read_jitter: When, after its nominal time, a read samples the servo
            [s]: uniform in [0, read_jitter), independently per read; it must
            stay below the read period 1/rate. Default 4 ms (assumed: the
            USB-serial adapter's 1 ms latency timer and the host's
            scheduling). The bus runs on the
            host's clock, not the servo's control loop, so a read meets the
            controller at a random phase of its loop; reads locked to the
            loop would see a limit cycle at the loop's rate at one phase
            only. A jitter under one simulation step changes nothing; 0
            locks the reads to the loop.
    """

    spec: ServoSpec
    controller: str
    p_gain: float = 32.0
    i_gain: float = 0.0
    d_gain: float = 0.0
    compliance_margin: float = 1.0
    compliance_slope: float = 32.0
    punch: float = 32.0
    torque_limit: float | None = None
    reading: str | None = None
    torque_gain: float = 1.0
    coulomb: float = 0.03
    stiction: float = 0.04
    load_friction: float = 0.0
    viscous: float = 0.01
    rotor_inertia: float = 0.004
    no_load_speed: float | None = None
    voltage: float = 12.0
    load_offset: float = 0.0
    load_noise: float = 1.0
    latency: float = 0.0
    read_jitter: float = 0.004

    def __post_init__(self) -> None:
        low, high = self.spec.voltage_range
        if not low <= self.voltage <= high:  # NaN fails too
            raise ScenarioError(
                "servo.voltage", self.voltage, f"must be in [{low}, {high}] V"
            )
        if self.reading is None:
            object.__setattr__(self, "reading", self.spec.reading)
        if self.reading not in self.spec.readings:
            reason = f"{self.spec.name} reads {', '.join(self.spec.readings)}"
            raise ScenarioError("servo.reading", self.reading, reason)
        if self.no_load_speed is None:
            if self._dc_motor:
                speed = self.voltage / self.spec.torque_constant
            else:
                speed = self.spec.no_load_speed * self.voltage / 12.0
            object.__setattr__(self, "no_load_speed", speed)
        if self.torque_limit is None:
            object.__setattr__(self, "torque_limit", float(self.duty_max))
        if self.controller == "compliance" and self.spec.protocol != 1:
            reason = "a protocol 1.0 (AX) controller; protocol 2.0 servos run 'pid'"
            raise ScenarioError("servo.controller", self.controller, reason)
        if self.controller not in ("pid", "compliance"):
            raise ScenarioError(
                "servo.controller", self.controller, "'pid' or 'compliance'"
            )
        for attr in ("torque_gain", "no_load_speed", "compliance_slope"):
            value = getattr(self, attr)
            if not np.isfinite(value) or value <= 0:
                raise ScenarioError(f"servo.{attr}", value, "must be > 0")
        if not np.isfinite(self.load_offset):
            raise ScenarioError("servo.load_offset", self.load_offset, "must be finite")
        for attr in (
            "coulomb",
            "stiction",
            "load_friction",
            "viscous",
            "rotor_inertia",
            "load_noise",
            "latency",
            "read_jitter",
            "p_gain",
            "i_gain",
            "d_gain",
            "compliance_margin",
            "punch",
        ):
            value = getattr(self, attr)
            if not np.isfinite(value) or value < 0:
                raise ScenarioError(f"servo.{attr}", value, "must be ≥ 0")
        if self.stiction < self.coulomb:
            raise ScenarioError("servo.stiction", self.stiction, "must be ≥ coulomb")
        if not 0 < self.torque_limit <= self.duty_max:
            raise ScenarioError(
                "servo.torque_limit",
                self.torque_limit,
                f"must be in (0, {self.duty_max}]",
            )

    @property
    def _dc_motor(self) -> bool:
        # read as a current or a PWM duty: the motor is the DC motor (k_t, R)
        # that decodes those readings
        return self.reading in ("current", "pwm")

    @property
    def duty_max(self) -> int:
        """Full duty [register units]: 1023 (protocol 1.0) or the PWM limit."""
        return DUTY_MAX if self.spec.protocol == 1 else int(self.spec.pwm_limit)

    @property
    def stall_torque(self) -> float:
        """Stall torque at the supply voltage [N·m]: ``k_t · V / R`` for a
        servo read by its current or PWM (:attr:`no_load_speed`'s rule),
        else the datasheet's."""
        if self._dc_motor:
            return self.spec.torque_constant * self.voltage / self.spec.resistance
        return float(self.spec.stall_torque(self.voltage))

    @property
    def torque_per_duty(self) -> float:
        """Output torque per register unit of duty at standstill [N·m]."""
        return self.torque_gain * self.stall_torque / self.duty_max

    def without_friction(self) -> ServoModel:
        """The same servo with frictionless gears."""
        return replace(self, coulomb=0.0, stiction=0.0, load_friction=0.0, viscous=0.0)

    def exact_calibration(self) -> ServoCalibration:
        """The calibration that maps this servo's reading onto its duty's torque.

        The joint torque is ``torque_per_duty · (duty − v · duty_max /
        no_load_speed)``. Present Load reads ``−(duty + load_offset)/1024 ·
        stall``, so: gain ``1024 · torque_per_duty / stall`` [-], offset
        ``−load_offset · torque_per_duty`` [N·m], direction −1, damping
        ``torque_per_duty · duty_max / no_load_speed`` [N·m·s/rad]. Present
        PWM and Present Current are decoded through the DC motor, back-EMF
        included, so: gain ``torque_gain``, offset ``−load_offset`` counts'
        torque, direction +1, damping 0. Friction and noise aside (the
        load-dependent friction is the simulator's, M3's, not the
        calibration's).
        """
        if self.reading == "load":
            return ServoCalibration(
                gain=1024 * self.torque_per_duty / self.stall_torque,
                offset=-self.load_offset * self.torque_per_duty,
                direction=-1,
                damping=self.torque_per_duty * self.duty_max / self.no_load_speed,
            )
        if self.reading == "pwm":
            per_count = self.torque_per_duty
        else:  # current: k_t per count of Present Current
            per_count = self.torque_gain * self.spec.torque_constant
            per_count *= self.spec.current_unit
        return ServoCalibration(
            gain=self.torque_gain, offset=-self.load_offset * per_count, direction=1
        )

    def current(self, duty, velocity):
        """The motor's current [A] at a duty [register units] and output
        speed [rad/s]: ``(d · V − k_t · ω) / R`` with d = duty / duty_max."""
        kt, r = self.spec.torque_constant, self.spec.resistance
        return (duty / self.duty_max * self.voltage - kt * velocity) / r


def mx28(**overrides) -> ServoModel:
    """The MX-28 at joint 1, tuned to the paper's Table I."""
    # torque_gain, load_offset and coulomb were fitted once (Nelder–Mead over
    # both servos) so that PaperEstimator on simulated series A at POS(0, 90)
    # gives Table I's running averages (of 20 samples)
    params = dict(
        spec=MX28,
        controller="pid",
        torque_gain=2.525,
        load_offset=17.53,
        coulomb=0.0206,
        stiction=1.3 * 0.0206,  # break-away assumed 30 % above sliding
        viscous=0.01,
        rotor_inertia=MX28.gear_ratio**2 * 1.0e-7,  # J_rotor assumed [kg·m²]
    )
    params.update(overrides)
    return ServoModel(**params)


def ax18a(**overrides) -> ServoModel:
    """The AX-18A at joint 2, tuned to the paper's Table I (see :func:`mx28`)."""
    # fitted together with the MX-28's (see mx28)
    params = dict(
        spec=AX18A,
        controller="compliance",
        torque_gain=1.788,
        load_offset=-2.065,
        coulomb=0.0147,
        stiction=1.3 * 0.0147,
        viscous=0.005,
        rotor_inertia=AX18A.gear_ratio**2 * 0.5e-7,  # J_rotor assumed [kg·m²]
    )
    params.update(overrides)
    return ServoModel(**params)


def _bam_servo(spec: ServoSpec, p_gain: float, voltage: float, overrides) -> ServoModel:
    """A protocol 2.0 servo with the BAM authors' M3 friction and armature
    (:mod:`dynamics.servo.bam`), its motor the catalogue's k_t and R."""
    bam = bam_model(spec.name, "m3")
    params = dict(
        spec=spec,
        controller="pid",
        p_gain=p_gain,
        voltage=voltage,
        coulomb=bam.coulomb,
        stiction=1.3 * bam.coulomb,  # break-away assumed 30 % above sliding
        load_friction=bam.load_friction,
        viscous=bam.viscous,
        rotor_inertia=bam.armature,
    )
    params.update(overrides)
    return ServoModel(**params)


def xl330(**overrides) -> ServoModel:
    """The XL330-M288 at 5 V: e-manual Position P Gain 400, BAM M3 friction."""
    return _bam_servo(XL330, 400.0, 5.0, overrides)


def mx64(**overrides) -> ServoModel:
    """The MX-64 (firmware 2.0) at 12 V: e-manual Position P Gain 850, BAM M3."""
    return _bam_servo(MX64_2, 850.0, 12.0, overrides)


def mx106(**overrides) -> ServoModel:
    """The MX-106 (firmware 2.0) at 12 V: e-manual Position P Gain 850, BAM M3."""
    return _bam_servo(MX106_2, 850.0, 12.0, overrides)


def paper_servos() -> tuple[ServoModel, ServoModel]:
    """The paper's two joint servos (MX-28 at the mount, AX-18A at joint 2)."""
    return mx28(), ax18a()


def _pid_gains(servo: ServoModel) -> tuple[float, float, float]:
    """(P [duty/tick], I [duty/(tick·s)], D [duty·s/tick]) of the registers
    (:class:`ServoModel`'s ``p_gain`` says where each conversion is from)."""
    p, i, d = float(servo.p_gain), float(servo.i_gain), float(servo.d_gain)
    if servo.spec.protocol == 1:  # e-manual MX-28
        return p / 8, i * 1000 / 2048, d * 4 / 1000
    # protocol 2.0, in PWM counts: P measured (½ K_PP), I and D by ½ K_PI, K_PD
    return p / 256, i / 131072 * 1000, d / 32 / 1000


class ServoController:
    """The position controllers of all joints, stepped at the simulation rate.

    Per joint in plain floats: it runs at every simulation step, for a
    handful of joints, where numpy's per-call overhead would dominate.
    """

    def __init__(self, servos: tuple[ServoModel, ...]) -> None:
        self._joints = [
            (
                s.controller == "pid",
                *_pid_gains(s),
                float(s.compliance_margin),
                DUTY_MAX / float(s.compliance_slope),  # [duty/tick]
                float(s.punch),
                float(s.torque_limit),
            )
            for s in servos
        ]
        self.torque_per_duty = np.array([s.torque_per_duty for s in servos])
        # [duty·s/rad]
        self.back_emf = np.array([s.duty_max / s.no_load_speed for s in servos])
        self.integral = [0.0] * len(servos)
        self.last_error = [0.0] * len(servos)

    def duty(
        self, goal_ticks: np.ndarray, present_ticks: np.ndarray, dt: float
    ) -> np.ndarray:
        """Signed duty of each servo [register units] for this control step."""
        out = []
        goals, present = np.asarray(goal_ticks).tolist(), present_ticks.tolist()
        for j, (pid, kp, ki, kd, margin, ramp, punch, limit) in enumerate(self._joints):
            error = goals[j] - present[j]  # [ticks]
            self.integral[j] += error * dt
            if pid:
                u = kp * error + ki * self.integral[j]
                u += kd * (error - self.last_error[j]) / dt
            elif abs(error) > margin:  # compliance: a ramp past a dead band
                u = math.copysign(punch + (abs(error) - margin) * ramp, error)
            else:
                u = 0.0
            self.last_error[j] = error
            out.append(min(max(float(round(u)), -limit), limit))
        return np.array(out)

    def motor_torque(self, duty: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Torque at the output shaft before gear friction [N·m].

        A DC motor's torque falls linearly with speed to zero at no-load speed
        (back-EMF); with duty d the line is ``k (d − v/v₀ · 1023)``.
        """
        return self.torque_per_duty * (duty - velocity * self.back_emf)
