"""The BAM authors' identified actuator models as priors: :func:`bam_model`.

The BAM project (Better Actuator Models, M. Duclusaud and G. Passault,
Rhoban, arXiv 2410.08650; Apache-2.0, ``bam_params/LICENSE``) identified the
MX-64, MX-106 and XL330 on a pendulum bench: a DC motor (k_t, R), an
armature inertia, and friction of their models M1 (Coulomb and viscous) and
M3 (a Coulomb friction that grows with the gearbox's torque). Their
parameter files ship in ``bam_params/`` unchanged; here they are read into
:class:`BamModel`, whose :meth:`~BamModel.calibration` is a friction prior in
skyscale's calibration terms (for a servo read by its current or PWM, whose
decoding holds the motor already) and which the simulator's defaults for
these servos use (``cosim.servo_model``).

BAM's M3 friction is ``friction_base + load_friction_base · |τ_ext − τ_m|``;
skyscale's calibration takes the load-dependent part on the joint's torque
τ (``ServoCalibration.load_friction``), and for a slowly moving joint
``τ_ext ≈ −τ_m ≈ −τ``, so that its ``load_friction`` is about twice BAM's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

from dynamics.exceptions import InvalidInput

from .calibration import ServoCalibration
from .catalogue import servo_spec

#: Catalogue name → the BAM parameter directory of that servo (the same
#: hardware whichever firmware: MX-64(1.0) and MX-64(2.0) share one).
_DIRECTORIES = {
    "XL330-M288": "xl330",
    "MX-64(1.0)": "mx64",
    "MX-64(2.0)": "mx64",
    "MX-106(1.0)": "mx106",
    "MX-106(2.0)": "mx106",
}

#: The models shipped: M1 (Coulomb–viscous), M3 (load-dependent).
MODELS = ("m1", "m3")


@dataclass(frozen=True)
class BamModel:
    """One identified BAM actuator model (output shaft, gear included).

    Attributes:
        servo: The catalogue name (:func:`dynamics.servo.servo_spec`).
        model: ``"m1"`` or ``"m3"``.
        kt: Torque constant [N·m/A]. resistance: Winding resistance [Ω].
        armature: Rotor inertia reflected at the output [kg·m²].
        coulomb: Coulomb friction, BAM's ``friction_base`` [N·m].
        viscous: Viscous friction, ``friction_viscous`` [N·m·s/rad].
        load_friction: BAM's ``load_friction_base`` [-] (0 for M1): the
            friction's growth with |τ_ext − τ_m|, the gearbox's torque.
        q_offset: The bench's angle offset [rad] (their rig's, not the servo's).
    """

    servo: str
    model: str
    kt: float
    resistance: float
    armature: float
    coulomb: float
    viscous: float
    load_friction: float
    q_offset: float

    def calibration(self) -> ServoCalibration:
        """A friction prior in skyscale's terms, for a servo read by its
        current or PWM duty (decoded through the DC motor: gain 1, offset 0,
        direction +1): Coulomb and viscous friction as identified, and the
        load-dependent term on the joint's torque, twice BAM's (module doc).
        Calibrate your own servos where you can: BAM's bench is not your
        arm's."""
        return ServoCalibration(
            coulomb=self.coulomb,
            damping=self.viscous,
            load_friction=2.0 * self.load_friction,
        )


def bam_model(servo: str, model: str = "m3") -> BamModel:
    """The BAM authors' identified model of ``servo`` (any case, a catalogue
    name: ``"XL330"``, ``"mx-106"``; unknown names list the known ones).

    Raises:
        InvalidInput: A servo BAM did not identify, or an unknown model.
    """
    spec = servo_spec(servo)
    if spec.name not in _DIRECTORIES:
        known = ", ".join(_DIRECTORIES)
        raise InvalidInput("servo", servo, f"BAM identified only {known}")
    if model not in MODELS:
        raise InvalidInput("model", model, f"one of {', '.join(MODELS)}")
    path = resources.files(__package__) / "bam_params"
    data = json.loads((path / _DIRECTORIES[spec.name] / f"{model}.json").read_text())
    return BamModel(
        servo=spec.name,
        model=model,
        kt=float(data["kt"]),
        resistance=float(data["R"]),
        armature=float(data["armature"]),
        coulomb=float(data["friction_base"]),
        viscous=float(data["friction_viscous"]),
        load_friction=float(data.get("load_friction_base", 0.0)),
        q_offset=float(data.get("q_offset", 0.0)),
    )
