"""Limits and units (issue 14): out-of-limit poses, text for numbers,
implausible payloads, angles that look like degrees, an IMU's flipped sign.
Each is refused, or said with the value, never a silent number."""

from __future__ import annotations

import numpy as np
import pytest
from estimator_data import static_recording

from cosim.cli import main
from dynamics import BaseMotion, InvalidInput, Payload
from estimator import BatchEstimator, Recording


def test_a_pose_outside_the_limits_is_an_error(capsys):
    assert main(["model", "--pose", "170,0"]) == 2
    err = capsys.readouterr().err
    assert "joint1 at 170°" in err and "[-90°, 90°]" in err


def test_text_is_not_a_number():
    with pytest.raises(InvalidInput, match="text, not a number"):
        Payload("0.2")


def test_an_implausible_payload_is_said():
    with pytest.warns(UserWarning, match="200.0 kg is implausible"):
        Payload(200.0)


def test_an_accelerometer_with_its_sign_flipped_is_said():
    with pytest.warns(UserWarning, match="sign flipped"):
        BaseMotion.from_imu((0, 0, 0, 1), (0, 0, 0), (0, 0, -9.81))
    at_rest = BaseMotion.from_imu((0, 0, 0, 1), (0, 0, 0), (0, 0, 9.81))
    np.testing.assert_allclose(at_rest.linear_acceleration, 0.0, atol=1e-12)


def test_angles_in_degrees_are_left_out_and_said(paper_arm):
    rec = static_recording(paper_arm, [(45, 45), (30, 60), (90, 0)], Payload(0.2))
    degrees = Recording(t=rec.t, q=np.degrees(rec.q), tau=rec.tau)
    with pytest.warns(UserWarning, match="look like degrees"):
        fit = BatchEstimator(paper_arm, noise_std=0.01).fit(
            Recording(
                t=np.r_[rec.t, rec.t[-1] + 1 + degrees.t],
                q=np.r_[rec.q, degrees.q],
                tau=np.r_[rec.tau, degrees.tau],
            )
        )
    assert fit.n_rejected == len(rec)  # the degree samples, not a wrong number
    assert fit.mass == pytest.approx(0.2, rel=1e-6)
