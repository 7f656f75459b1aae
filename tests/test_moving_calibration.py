"""Calibration on a moving arm (estimator.moving_calibration).

Readings made from a known calibration (gain, offset, Coulomb and viscous
friction) on a swinging one-joint arm, with noise on the readings as large
as the Coulomb term: the fit must find the calibration again, unbiased by
that noise (the readings are the regressand), and an estimator using it
must weigh a payload it has not seen.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from estimator_data import swing_recording

from dynamics import ArmModel
from dynamics.servo import ServoCalibration
from estimator import BatchEstimator, calibrate

URDF = Path(__file__).parent / "data" / "pendulum.urdf"
TRUE = ServoCalibration(gain=0.8, offset=0.01, direction=-1, coulomb=0.02, damping=0.01)
NOISE = 0.02  # [N·m] on the joint torque


@pytest.fixture(scope="module")
def pendulum():
    return ArmModel.from_urdf(URDF, "mount", "tip")


def _run(arm, mass, seed):
    rec = swing_recording(arm, mass, seed, NOISE)
    # what the servo reads: the joint torque through the calibration, inverted
    side, v = np.sign(rec.v), rec.v
    reading = (rec.tau - TRUE.offset + TRUE.coulomb * side + TRUE.damping * v) / (
        TRUE.gain * TRUE.direction
    )
    return replace(rec, tau=reading)


def test_a_moving_calibration_finds_the_servo_again(pendulum):
    runs = [_run(pendulum, m, seed=k) for k, m in enumerate((0.0, 0.2, 0.5))]
    result = calibrate(pendulum, runs, moving=True)
    (cal,) = result.calibrations.values()
    assert cal.direction == TRUE.direction
    # unbiased: within a few of the least-squares σ (NOISE over ~4,000
    # sliding samples and the torque's spread of ~0.5 N·m: σ_g ≈ 1e-3)
    assert cal.gain == pytest.approx(TRUE.gain, abs=0.01)
    assert cal.offset == pytest.approx(TRUE.offset, abs=0.003)
    assert cal.coulomb == pytest.approx(TRUE.coulomb, abs=0.003)
    assert cal.damping == pytest.approx(TRUE.damping, abs=0.003)
    assert result.noise_std[0] == pytest.approx(NOISE, rel=0.1)
    assert result.cv_rms[0] == pytest.approx(NOISE, rel=0.15)


def test_a_moving_calibration_weighs_a_payload_it_has_not_seen(pendulum):
    # calibrated on 0, 0.2 and 0.5 kg, weighing 0.3 kg on another run
    runs = [_run(pendulum, m, seed=10 + k) for k, m in enumerate((0.0, 0.2, 0.5))]
    moving = calibrate(pendulum, runs, moving=True).calibrations["joint1"]
    weighed = _run(pendulum, 0.3, seed=20)
    fit = BatchEstimator(pendulum, {"joint1": moving}, com=(0, 0, 0)).fit(weighed)
    assert abs(fit.mass - 0.3) <= 3 * fit.mass_std
    assert fit.mass_std < 0.01
