"""A one-joint arm on every path: batch, online, calibration, the CLI.

The arm is tests/data/pendulum.urdf (the XL330 bench's shape: a 0.10 m arm
hanging down). One joint's torque tells m·c only in the arm's plane, two
combinations of four unknowns: the mass alone needs the centre of mass
known, as the paper assumed (the object centred on the grasp point).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from dynamics import ArmModel, Payload
from estimator import BatchEstimator, OnlineEstimator, Recording, calibrate

URDF = Path(__file__).parent / "data" / "pendulum.urdf"
NOISE = 0.002  # [N·m]
MASS = 0.2  # [kg]


@pytest.fixture(scope="module")
def pendulum():
    return ArmModel.from_urdf(URDF, "mount", "tip")


def _swing(arm, mass, seed, n=400):
    """A slow 0.6 rad swing at 0.3 Hz, noisy torques of the payload ``mass``."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.02
    q = (0.6 * np.sin(2 * np.pi * 0.3 * t))[:, None]
    tau = np.array([arm.joint_torques(qk, payload=Payload(mass)) for qk in q])
    tau += NOISE * rng.standard_normal(tau.shape)
    return Recording(t=t, q=q, tau=tau, truth={"mass": np.full(n, mass)})


def test_the_batch_and_the_online_estimator_weigh_on_one_joint(pendulum):
    rec = _swing(pendulum, MASS, seed=1)
    batch = BatchEstimator(pendulum, com=(0.0, 0.0, 0.0), noise_std=NOISE).fit(rec)
    # the σ of the mass from the torque's noise: the lever arm m g L sin q
    # averaged over the swing; 3σ of the estimator's own figure
    assert batch.valid
    assert abs(batch.mass - MASS) <= 3 * batch.mass_std
    assert batch.mass_std < 0.01 * MASS
    online = OnlineEstimator(pendulum, com=(0.0, 0.0, 0.0), noise_std=NOISE)
    estimates = online.run(rec)
    last = estimates[-1]
    assert last.valid
    assert last.mass == pytest.approx(batch.mass, rel=0.02)  # issue 12's target
    assert not any("change" in e.events for e in estimates)


def test_without_a_known_centre_of_mass_one_joint_says_it_cannot_tell(pendulum):
    fit = BatchEstimator(pendulum, noise_std=NOISE).fit(_swing(pendulum, MASS, seed=2))
    assert not fit.valid
    assert not fit.identifiable[0]


def test_calibration_on_one_joint(pendulum):
    runs = [_swing(pendulum, m, seed=3 + k) for k, m in enumerate((0.0, 0.1, 0.3))]
    result = calibrate(pendulum, runs)
    (cal,) = result.calibrations.values()
    # exact torques plus white noise: gain 1 and offset 0 within a few σ of
    # their least-squares scatter (noise over thousands of samples)
    assert cal.gain == pytest.approx(1.0, abs=0.02)
    assert abs(cal.offset) < 5 * NOISE
    assert result.noise_std[0] == pytest.approx(NOISE, rel=0.2)
    assert cal.noise_std == result.noise_std[0]  # carried by the calibration


def test_the_cli_fits_a_one_joint_recording_with_a_known_com(
    pendulum, tmp_path, capsys
):
    path = tmp_path / "swing.npz"
    _swing(pendulum, MASS, seed=4).save(path)
    argv = ["fit", str(path), "--urdf", str(URDF), "--mount", "mount", "--tool", "tip"]
    assert main([*argv, "--com", "0,0,0", "--noise-std", str(NOISE)]) == 0
    out = capsys.readouterr().out
    mass, std = (
        float(x) for x in re.search(r"mass \[kg\]\s+(\S+)\s+(\S+)", out).groups()
    )
    assert abs(mass - MASS) <= 3 * std
    assert "valid True" in out


@pytest.mark.slow  # compiles an FMU
def test_the_exported_fmu_of_a_one_joint_arm_steps_as_the_estimator(pendulum, tmp_path):
    from cosim.fmu import export_fmu
    from cosim.fmu.estimator_fmu import input_names
    from cosim.fmu.fmu_slave import FmuSlave

    options = {"com": (0.0, 0.0, 0.0), "noise_std": NOISE}
    path = export_fmu(tmp_path / "pendulum.fmu", pendulum, **options)
    rec = _swing(pendulum, MASS, seed=5, n=150)
    expected = [e.mass for e in OnlineEstimator(pendulum, **options).run(rec)]
    with FmuSlave(path) as fmu:
        assert fmu.get(["gain[1]"])[0] == 1.0  # per-joint names for any nq
        write, read = fmu.writer(input_names(1)), fmu.reader(["mass"])
        got = []
        for k in range(len(rec)):
            base = [0.0, 0.0, 0.0, 1.0] + [0.0] * 9
            write([rec.q[k, 0], rec.tau[k, 0], 0.0, 0.0, *base])
            fmu.step(rec.t[k], 0.02)
            got.append(read()[0])
    # the FMU holds the last finite value where the estimator says NaN
    finite = np.isfinite(expected)
    np.testing.assert_allclose(
        np.array(got)[finite], np.array(expected)[finite], rtol=1e-9
    )
    assert finite[-50:].all()
