"""A recording knows the arm it was made on (issue 14): joint names and a
fingerprint of the model travel with it, and a recording of another arm is
refused by the estimators, with both arms named."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from estimator_data import static_recording

from cosim.cli import main
from dynamics import ArmModel, Payload, urdf_path
from estimator import BatchEstimator, OnlineEstimator, Recording, calibrate
from estimator.exceptions import ArmMismatch

PENDULUM = Path(__file__).parent / "data" / "pendulum.urdf"


def _made_on(arm):
    rec = static_recording(arm, [(45, 45), (30, 60)], Payload(0.2))
    return Recording(t=rec.t, q=rec.q, tau=rec.tau, arm=arm.identity)


def test_the_arm_travels_with_the_file(tmp_path, paper_arm):
    rec = _made_on(paper_arm)
    rec.save(tmp_path / "run.npz")
    loaded = Recording.load(tmp_path / "run.npz")
    assert loaded.arm == paper_arm.identity
    assert loaded.select(slice(0, 3)).arm == paper_arm.identity
    assert len(paper_arm.identity["fingerprint"]) == 12


def test_another_arms_recording_is_refused_with_both_names(paper_arm):
    pendulum = ArmModel.from_urdf(PENDULUM, "mount", "tip")
    rec = _made_on(paper_arm)
    for run in (
        lambda: BatchEstimator(pendulum).fit(rec),
        lambda: OnlineEstimator(pendulum).run(rec),
        lambda: calibrate(pendulum, [rec], [0.2]),
    ):
        with pytest.raises(ArmMismatch) as err:
            run()
        assert "skyscale_paper_arm" in str(err.value) and "pendulum" in str(err.value)


def test_same_joints_another_model_is_said(tmp_path, paper_arm):
    # link1 100 g heavier (the mount's own mass would not count: the UAV's)
    heavier = (
        urdf_path("paper_arm.urdf")
        .read_text()
        .replace('<mass value="0.0657955"/>', '<mass value="0.1657955"/>')
    )
    other = ArmModel.from_urdf_string(heavier)
    assert other.identity["fingerprint"] != paper_arm.identity["fingerprint"]
    with pytest.warns(UserWarning, match="another geometry or inertia"):
        BatchEstimator(other, noise_std=0.01).fit(_made_on(paper_arm))
    # the same model: nothing said
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        BatchEstimator(paper_arm, noise_std=0.01).fit(_made_on(paper_arm))


def test_skyscale_fit_refuses_another_arms_recording(tmp_path, capsys, paper_arm):
    _made_on(paper_arm).save(tmp_path / "good.npz")
    argv = ["fit", str(tmp_path / "good.npz"), "--urdf", str(PENDULUM)]
    assert main([*argv, "--mount", "mount", "--tool", "tip"]) == 2
    err = capsys.readouterr().err
    assert "skyscale_paper_arm" in err and "pendulum" in err
