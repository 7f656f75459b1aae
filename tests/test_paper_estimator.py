"""PaperEstimator: the paper's Listing 1 with its slips fixed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dynamics import AX18A, MX28
from estimator import PaperEstimator, Recording

WINDOWS = (10, 20, 30)


def listing_loads(pos1, pos2, mass, drone_angle=0.0, drone_vert_acc=0.0):
    """The loads for which the listing's own model gives ``mass`` at both joints.

    Lines 46–47 solved for T1 and T2, then lines 34–35 for the loads; written
    out here rather than taken from the class under test.
    """
    alpha = drone_angle + (pos1 - 2048) * 0.088
    beta = (pos2 - 512) * 0.29
    lever1 = 0.0733 * math.sin(alpha * math.pi / 180)
    lever2 = 0.1055 * math.sin((alpha + beta) * math.pi / 180)
    lever12 = lever1 + lever2
    weight = 0.06 * (drone_vert_acc + 9.81)
    t1 = -mass * 9.81 * lever12 / 2.4 - (lever1 * 0.9 + lever12) * weight
    t2 = -mass * 9.81 * lever2 / 1.65 - lever2 * 0.5 * weight
    return t1 / 2.5, t2 / 1.8


# ----------------------------------------------------------- hand-computed
def test_pos_0_90_by_hand():
    # POS(0, 90): pos1 = 2048, pos2 = 512 + round(90 / 0.29) = 822
    out = PaperEstimator().update(2048, 822, -0.1, -0.2)
    alpha = (2048 - 2048) * 0.088  # 0°
    beta = (822 - 512) * 0.29  # 89.9°
    lever1 = 0.0733 * math.sin(alpha * math.pi / 180)  # 0 m
    lever2 = 0.1055 * math.sin((alpha + beta) * math.pi / 180)
    lever12 = lever1 + lever2
    weight = 0.06 * (0.0 + 9.81)
    t1, t2 = -0.1 * 2.5, -0.2 * 1.8
    noload1 = (lever1 * 0.9 + lever12) * weight
    noload2 = lever2 * 0.5 * weight
    mass_j1 = (t1 + noload1) / lever12 / -9.81 * 2.4
    mass_j2 = (t2 + noload2) / lever2 / -9.81 * 1.65
    assert out.mass_j1 == pytest.approx(mass_j1, abs=1e-12)
    assert out.mass_j2 == pytest.approx(mass_j2, abs=1e-12)
    assert out.mass == pytest.approx((mass_j1 + mass_j2) / 2, abs=1e-12)
    # with pencil: lever2 ≈ 0.1055 m, so mass_j2 ≈ (0.36/0.1055 − 0.2943)·1.65/9.81
    assert out.mass_j2 == pytest.approx(
        (0.36 / 0.1055 - 0.2943) * 1.65 / 9.81, abs=1e-4
    )
    assert out.valid


def test_pos_45_45_by_hand_with_vertical_acceleration():
    # POS(45, 45): pos1 = 2048 + round(45 / 0.088) = 2559, pos2 = 512 + 155 = 667
    out = PaperEstimator().update(2559, 667, -0.2, -0.3, drone_vert_acc=1.5)
    alpha = 511 * 0.088  # 44.968°
    beta = 155 * 0.29  # 44.95°
    lever1 = 0.0733 * math.sin(alpha * math.pi / 180)
    lever2 = 0.1055 * math.sin((alpha + beta) * math.pi / 180)
    lever12 = lever1 + lever2
    weight = 0.06 * (1.5 + 9.81)  # line 16: the servos feel the acceleration
    mass_j1 = (-0.2 * 2.5 + (lever1 * 0.9 + lever12) * weight) / lever12 / -9.81 * 2.4
    mass_j2 = (-0.3 * 1.8 + lever2 * 0.5 * weight) / lever2 / -9.81 * 1.65
    assert out.mass_j1 == pytest.approx(mass_j1, abs=1e-12)
    assert out.mass_j2 == pytest.approx(mass_j2, abs=1e-12)
    assert out.mass == pytest.approx((mass_j1 + mass_j2) / 2, abs=1e-12)


def test_pos_90_0_by_hand():
    # POS(90, 0): pos1 = 2048 + round(90 / 0.088) = 3071, pos2 = 512
    out = PaperEstimator().update(3071, 512, -0.25, -0.15)
    alpha = 1023 * 0.088  # 90.024°
    lever1 = 0.0733 * math.sin(alpha * math.pi / 180)
    lever2 = 0.1055 * math.sin((alpha + 0.0) * math.pi / 180)
    lever12 = lever1 + lever2
    weight = 0.06 * 9.81
    mass_j1 = (-0.25 * 2.5 + (lever1 * 0.9 + lever12) * weight) / lever12 / -9.81 * 2.4
    mass_j2 = (-0.15 * 1.8 + lever2 * 0.5 * weight) / lever2 / -9.81 * 1.65
    assert out.mass_j1 == pytest.approx(mass_j1, abs=1e-12)
    assert out.mass_j2 == pytest.approx(mass_j2, abs=1e-12)


@pytest.mark.parametrize(
    ("pos1", "pos2", "mass", "drone_angle", "drone_vert_acc"),
    [
        (2048, 822, 0.138, 0.0, 0.0),  # POS(0, 90)
        (2559, 667, 0.273, 0.0, 0.0),  # POS(45, 45)
        (3071, 512, 0.360, 0.0, 0.0),  # POS(90, 0)
        (2559, 667, 0.273, 5.0, -2.0),  # tilted and sinking
    ],
)
def test_consistent_loads_give_the_mass(pos1, pos2, mass, drone_angle, drone_vert_acc):
    load1, load2 = listing_loads(pos1, pos2, mass, drone_angle, drone_vert_acc)
    assert abs(load1) < 1 and abs(load2) < 1  # loads a servo could report
    out = PaperEstimator().update(pos1, pos2, load1, load2, drone_angle, drone_vert_acc)
    assert out.mass_j1 == pytest.approx(mass, abs=1e-12)
    assert out.mass_j2 == pytest.approx(mass, abs=1e-12)
    assert out.mass == pytest.approx(mass, abs=1e-12)
    assert out.valid


# -------------------------------------------------------- running averages
POSE = (2559, 667)


def feed(estimator, mass, count=1):
    load1, load2 = listing_loads(*POSE, mass)
    for _ in range(count):
        out = estimator.update(*POSE, load1, load2)
    return out


@pytest.mark.parametrize("average", ["exponential", "window"])
def test_constant_input_converges_to_it(average):
    out = feed(PaperEstimator(average=average), 0.273, count=100)
    assert set(out.averages) == set(WINDOWS)
    for value in out.averages.values():
        assert value == pytest.approx(0.273, abs=1e-12)


def step(average, n):
    """Running average of window n halfway through and after n samples of 1 kg."""
    est = PaperEstimator(average=average)
    feed(est, 0.0, count=3 * n)
    halfway = feed(est, 1.0, count=n // 2)
    done = feed(est, 1.0, count=n - n // 2)
    return halfway.averages[n], done.averages[n]


@pytest.mark.parametrize("n", WINDOWS)
def test_step_window_is_exact_exponential_is_not(n):
    win_half, win = step("window", n)
    _, exp = step("exponential", n)
    assert win_half == pytest.approx((n // 2) / n, abs=1e-12)
    assert win == pytest.approx(1.0, abs=1e-12)
    # (avg·N + 1)/(N + 1) leaves N/(N + 1) of the gap per sample
    assert exp == pytest.approx(1 - (n / (n + 1)) ** n, abs=1e-12)
    assert win - exp > 0.3  # 1 − (N/(N+1))^N ≈ 1 − 1/e for every N here


def test_window_uses_fewer_samples_at_the_start():
    est = PaperEstimator(average="window")
    first = feed(est, 0.1)
    second = feed(est, 0.4)
    for n in WINDOWS:
        assert first.averages[n] == pytest.approx(0.1, abs=1e-12)
        assert second.averages[n] == pytest.approx(0.25, abs=1e-12)


def test_exponential_starts_from_the_first_sample_and_remembers():
    est = PaperEstimator(average="exponential")
    first = feed(est, 0.2)
    second = feed(est, 0.5)
    for n in WINDOWS:
        assert first.averages[n] == pytest.approx(0.2, abs=1e-12)  # not 0.2/(n+1)
        # Fix 2: the previous call's average is remembered
        assert second.averages[n] == pytest.approx((0.2 * n + 0.5) / (n + 1), abs=1e-12)


def test_reset_forgets():
    est = PaperEstimator()
    feed(est, 0.2, count=5)
    est.reset()
    out = feed(est, 0.5)
    assert all(v == pytest.approx(0.5, abs=1e-12) for v in out.averages.values())


def test_output_is_frozen():
    out = feed(PaperEstimator(), 0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.mass = 1.0
    with pytest.raises(TypeError):
        out.averages[20] = 1.0


# ------------------------------------------------------------------ Fix 4
def test_drone_angle_shifts_alpha_only():
    theta = 0.88  # 10 MX-28 ticks
    loads = (-0.2, -0.3)
    tilted = PaperEstimator().update(2300, 600, *loads, drone_angle=theta)
    moved = PaperEstimator().update(2300 + theta / 0.088, 600, *loads)
    assert tilted.mass_j1 == pytest.approx(moved.mass_j1, abs=1e-12)
    assert tilted.mass_j2 == pytest.approx(moved.mass_j2, abs=1e-12)
    # the listing's lines 24–25 would also have shifted beta
    twice = PaperEstimator().update(2300 + theta / 0.088, 600 + theta / 0.29, *loads)
    assert abs(twice.mass_j2 - tilted.mass_j2) > 1e-3


# ---------------------------------------------------------- degenerate input
def settled_estimator():
    est = PaperEstimator()
    before = feed(est, 0.273, count=3)
    return est, dict(before.averages)


def test_straight_down_is_flagged_and_leaves_the_averages():
    est, before = settled_estimator()
    out = est.update(2048, 512, -0.1, -0.1)  # POS(0, 0): both levers 0
    assert not out.valid
    assert math.isnan(out.mass_j1) and math.isnan(out.mass_j2) and math.isnan(out.mass)
    assert dict(out.averages) == before


@pytest.mark.parametrize(
    "sample",
    [
        (2559, 667, math.nan, -0.3),
        (2559, 667, -0.2, math.inf),
        (math.inf, 667, -0.2, -0.3),
        (2559, 667, -0.2, -0.3, math.nan),
    ],
)
def test_non_finite_input_is_flagged_and_leaves_the_averages(sample):
    est, before = settled_estimator()
    out = est.update(*sample)
    assert not out.valid
    assert math.isnan(out.mass)
    assert dict(out.averages) == before


def test_zero_lever2_uses_joint_1():
    # alpha = 145·0.088 = 12.76°, beta = −44·0.29 = −12.76°: arm 2 hangs down
    est, before = settled_estimator()
    out = est.update(2193, 468, -0.1, -0.1)
    assert math.isnan(out.mass_j2)
    assert math.isfinite(out.mass_j1)
    assert out.mass == out.mass_j1
    assert out.valid
    assert dict(out.averages) != before


def test_round_off_lever_counts_as_zero():
    # alpha + beta = 170.72° + 9.28° = 180°: sin gives 1e-17, not 0
    out = PaperEstimator().update(3988, 544, -0.1, -0.1)
    assert math.isnan(out.mass_j2)
    assert out.mass == out.mass_j1


@pytest.mark.parametrize("average", ["median", "Window", ""])
def test_unknown_average_is_named(average):
    with pytest.raises(ValueError, match=repr(average)):
        PaperEstimator(average=average)


@pytest.mark.parametrize("windows", [(), (0,), (20, -1), (2.5,)])
def test_bad_windows(windows):
    with pytest.raises(ValueError, match="windows"):
        PaperEstimator(windows=windows)


# -------------------------------------------------------------------- run
def small_recording():
    ticks = np.array([[2559, 667], [2559, 667], [2048, 512], [3071, 512], [2048, 822]])
    loads = np.array(
        [[-0.2, -0.3], [-0.21, -0.29], [-0.1, -0.1], [-0.3, -0.2], [-0.1, -0.2]]
    )
    t = 0.02 * np.arange(len(ticks))
    return Recording.from_raw(t, [MX28, AX18A], ticks, load=loads), ticks, loads


@pytest.mark.parametrize("average", ["exponential", "window"])
def test_run_equals_repeated_update(average):
    recording, ticks, loads = small_recording()
    angle = np.array([0.0, 1.0, 0.0, -2.0, 0.5])
    acc = np.array([0.0, 0.3, 0.0, 0.0, -0.4])
    est = PaperEstimator(average=average)
    est.update(2559, 667, -0.5, -0.5)  # run must not carry this over
    result = est.run(recording, drone_angle=angle, drone_vert_acc=acc)
    ref = PaperEstimator(average=average)
    outs = [
        ref.update(*ticks[k], *loads[k], angle[k], acc[k]) for k in range(len(ticks))
    ]
    np.testing.assert_array_equal(result.t, recording.t)
    np.testing.assert_array_equal(result.mass_j1, [o.mass_j1 for o in outs])
    np.testing.assert_array_equal(result.mass_j2, [o.mass_j2 for o in outs])
    np.testing.assert_array_equal(result.mass, [o.mass for o in outs])
    np.testing.assert_array_equal(result.valid, [o.valid for o in outs])
    assert result.valid.tolist() == [True, True, False, True, True]
    assert set(result.averages) == set(WINDOWS)
    for n in WINDOWS:
        np.testing.assert_array_equal(result.averages[n], [o.averages[n] for o in outs])


def test_run_without_drone_arrays_is_hover():
    recording, ticks, loads = small_recording()
    result = PaperEstimator().run(recording)
    ref = PaperEstimator()
    expected = [ref.update(*ticks[k], *loads[k]).mass for k in range(len(ticks))]
    np.testing.assert_array_equal(result.mass, expected)


def test_run_needs_the_raw_fields():
    t = 0.02 * np.arange(3)
    plain = Recording(t=t, q=np.zeros((3, 2)), tau=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="position_ticks"):
        PaperEstimator().run(plain)
    half = Recording(
        t=t,
        q=np.zeros((3, 2)),
        tau=np.zeros((3, 2)),
        raw={"position_ticks": np.full((3, 2), 2048.0)},
    )
    with pytest.raises(ValueError, match="load_fraction"):
        PaperEstimator().run(half)


def test_run_rejects_a_wrong_drone_array():
    recording, _, _ = small_recording()
    with pytest.raises(ValueError, match="drone_angle"):
        PaperEstimator().run(recording, drone_angle=np.zeros(4))
