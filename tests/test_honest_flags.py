"""valid means the residuals agree with the noise model (estimator.batch.estimator).

A fit whose residuals are several of χ²'s own standard deviations off its
noise model (a load change inside the recording, a noise four times what
the estimator was told) must not say valid, whatever else looks fine.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dynamics import ArmModel, Payload
from estimator import BatchEstimator, Recording
from estimator.batch.estimator import CHI2_SIGMAS

URDF = Path(__file__).parent / "data" / "pendulum.urdf"
NOISE = 0.002  # [N·m]


@pytest.fixture(scope="module")
def pendulum():
    return ArmModel.from_urdf(URDF, "mount", "tip")


def _swing(arm, masses, noise, seed=0):
    n = len(masses)
    t = np.arange(n) * 0.02
    q = (0.6 * np.sin(2 * np.pi * 0.3 * t))[:, None]
    tau = np.array(
        [
            arm.joint_torques(qk, payload=Payload(m))
            for qk, m in zip(q, masses, strict=True)
        ]
    )
    tau += noise * np.random.default_rng(seed).standard_normal(tau.shape)
    return Recording(t=t, q=q, tau=tau)


def test_a_fit_that_agrees_with_its_noise_is_valid(pendulum):
    fit = BatchEstimator(pendulum, com=(0, 0, 0), noise_std=NOISE).fit(
        _swing(pendulum, [0.2] * 400, NOISE)
    )
    assert fit.valid and fit.extras["consistent"]
    # χ²/dof of white noise over 400 samples: 1 ± √(2/400) = 1 ± 0.07
    assert abs(fit.extras["chi2_per_dof"] - 1.0) < CHI2_SIGMAS * np.sqrt(2 / 400)


def test_noise_four_times_what_it_was_told_is_not_valid(pendulum):
    fit = BatchEstimator(pendulum, com=(0, 0, 0), noise_std=NOISE).fit(
        _swing(pendulum, [0.2] * 400, 4 * NOISE)
    )
    assert fit.extras["chi2_per_dof"] > 10  # 16 expected
    assert not fit.valid
    # the σ is widened by √(χ²/dof): an honest width though not valid
    told = BatchEstimator(pendulum, com=(0, 0, 0), noise_std=4 * NOISE).fit(
        _swing(pendulum, [0.2] * 400, 4 * NOISE)
    )
    assert fit.mass_std == pytest.approx(told.mass_std, rel=0.2)


def test_a_load_change_inside_the_recording_is_not_valid(pendulum):
    masses = [0.2] * 200 + [0.3] * 200
    fit = BatchEstimator(pendulum, com=(0, 0, 0), noise_std=NOISE).fit(
        _swing(pendulum, masses, NOISE)
    )
    assert not fit.valid
    assert not fit.extras["consistent"]


def test_a_load_change_is_not_valid_with_the_noise_learnt_either(pendulum):
    masses = [0.2] * 200 + [0.3] * 200
    fit = BatchEstimator(pendulum, com=(0, 0, 0)).fit(_swing(pendulum, masses, NOISE))
    assert not fit.valid  # the scatter within segments is small: χ² sees the jump


def test_a_recording_with_a_load_change_is_fitted_per_segment(pendulum):
    masses = [0.2] * 300 + [0.35] * 300
    rec = _swing(pendulum, masses, NOISE)
    parts = BatchEstimator(pendulum, com=(0, 0, 0), noise_std=NOISE).fit_segments(rec)
    assert len(parts) == 2
    (_, end, first), (start, _, second) = parts
    assert end < 6.0 < start  # the true change at 6 s, its transients left out
    for estimate, mass in ((first, 0.2), (second, 0.35)):
        assert estimate.valid
        assert abs(estimate.mass - mass) <= 3 * estimate.mass_std


def test_skyscale_fit_segments(pendulum, tmp_path, capsys):
    import json

    from cosim.cli import main

    _swing(pendulum, [0.2] * 300 + [0.35] * 300, NOISE).save(tmp_path / "run.npz")
    argv = ["fit", str(tmp_path / "run.npz"), "--urdf", str(URDF)]
    argv += ["--mount", "mount", "--tool", "tip", "--com", "0,0,0"]
    assert main([*argv, "--noise-std", str(NOISE), "--segments", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [round(r["mass_kg"], 2) for r in rows] == [0.2, 0.35]


def test_a_mass_below_zero_is_never_valid():
    # readings 0.2 kg's torque short of the arm's own (a calibration off):
    # the filter's mass goes to −0.2 kg with a std of grams, and must not
    # call that valid; 0.2 kg more, the same readings are a valid 0 kg
    from estimator import OnlineEstimator

    arm = ArmModel.from_urdf()
    poses = np.radians([(45, 45), (30, 60), (60, 10)])
    q = np.repeat(poses, 100, axis=0)
    rng = np.random.default_rng(1)
    light = [
        arm.joint_torques(x)
        - (arm.joint_torques(x, payload=Payload(0.2)) - arm.joint_torques(x))
        for x in q
    ]
    tau = np.array(light) + 0.002 * rng.standard_normal((len(q), 2))
    est = OnlineEstimator(arm, noise_std=0.002, com=(0, 0, 0))
    states = [est.update(k * 0.02, q[k], tau[k]) for k in range(len(q))]
    assert states[-1].mass == pytest.approx(-0.2, abs=0.01)
    assert not any(e.valid for e in states)
