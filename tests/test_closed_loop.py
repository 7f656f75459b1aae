"""The closed loop: skyscale's UAV FMU flies with the estimate fed forward."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.fmu.closed_loop import run_closed_loop
from cosim.fmu.uav_fmu import UavParameters
from dynamics import ArmModel

pytestmark = pytest.mark.slow  # a calibration fit and three 7 s co-simulations

G = 9.81
PAYLOAD = 0.3  # [kg]
DETECTION = 0.2  # [s] issue 4's settling target for the online estimate


@pytest.fixture(scope="module")
def runs():
    # the calibration the product fits (skyscale demo's); with the servos'
    # exact calibration and a noise of 4 mN·m the estimate came later here
    # (84 mm of peak sag), a difference not yet understood
    result = run_closed_loop(modes=("arm", "estimate", "true"), held=2.0)
    return {r.mode: r for r in result}


def test_the_estimate_fed_forward_cuts_the_sag_after_a_grasp(runs):
    arm = ArmModel.from_urdf()
    hanging = arm.composite_inertia(np.radians([45, 45])).mass + PAYLOAD
    total = UavParameters().mass + hanging  # [kg] the whole vehicle
    # told of the payload DETECTION after the grasp instead of at it, the
    # vehicle falls at most ½ (m g / M) DETECTION² further than with the truth
    lag = 0.5 * PAYLOAD * G / total * DETECTION**2  # [m]
    assert runs["estimate"].altitude_peak <= runs["true"].altitude_peak + lag
    # not told at all, it falls much further than that before its integral
    # action catches up
    assert runs["arm"].altitude_peak > runs["true"].altitude_peak + 3 * lag
    assert runs["estimate"].altitude_peak < runs["arm"].altitude_peak


def test_the_loop_estimated_the_payload(runs):
    estimates = runs["estimate"].result.estimates
    t = runs["estimate"].result.recording.t
    held = (t > 4.0) & (estimates["valid"] > 0.5)
    assert np.median(estimates["mass"][held]) == pytest.approx(PAYLOAD, abs=0.02)
