"""Recording: construction, raw decoding, slicing, files, and bad samples."""

from __future__ import annotations

import numpy as np
import pytest
from estimator_data import motion_signs

from dynamics import AX18A, MX28, BaseMotion
from estimator import BadSample, BadShape, Recording, RecordingFileError

SERVOS = [MX28, AX18A]


def _raw(n=5):
    t = np.arange(n) * 0.02
    ticks = np.tile([2048 + 512, 512 + 155], (n, 1))  # POS(45, ~45)
    load = np.tile([-0.1, -0.2], (n, 1))
    return t, ticks, load


def test_from_raw_decodes_through_the_servo_models():
    t, ticks, load = _raw()
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, voltage=12.0)
    np.testing.assert_allclose(
        rec.q[0], [MX28.ticks_to_rad(2560), AX18A.ticks_to_rad(667)]
    )
    np.testing.assert_allclose(rec.tau[0], [-0.1 * 2.5, -0.2 * 1.8])
    np.testing.assert_array_equal(rec.raw["position_ticks"], ticks)
    np.testing.assert_allclose(rec.raw["load_fraction"], load)
    assert not rec.saturated.any()


def test_from_raw_register_and_saturation():
    t, ticks, _ = _raw(3)
    register = np.array([[100, 1024 + 100], [1023, 0], [2047, 1024]])
    rec = Recording.from_raw(t, SERVOS, ticks, load_register=register)
    np.testing.assert_allclose(rec.tau[0], [100 / 1024 * 2.5, -100 / 1024 * 1.8])
    np.testing.assert_array_equal(
        rec.saturated, [[False, False], [True, False], [True, False]]
    )


@pytest.mark.parametrize(
    "where,value,field",
    [
        ("ticks", 4096, "position_ticks[0]"),
        ("ticks", -1, "position_ticks[0]"),
        ("load", 1.5, "load[0]"),
        ("load", np.nan, "load[0]"),
    ],
)
def test_from_raw_bad_reading_raises_or_drops_with_a_report(where, value, field):
    t, ticks, load = _raw()
    (ticks if where == "ticks" else load)[2, 0] = value
    with pytest.raises(BadSample) as err:
        Recording.from_raw(t, SERVOS, ticks, load=load)
    assert err.value.index == 2 and err.value.field == field
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, on_bad="drop")
    assert len(rec) == 4
    np.testing.assert_array_equal(rec.t, t[[0, 1, 3, 4]])
    ((index, name, reason),) = rec.raw["dropped"]
    assert (index, name) == (2, field) and reason


def test_from_raw_bad_supply_at_one_sample_is_that_samples():
    # the voltage scales each load to a torque: one out of the servos'
    # range (or NaN) makes only its own sample bad, named by the load
    t, ticks, load = _raw()
    for bad in (20.0, np.nan):
        volts = np.full(len(t), 12.0)
        volts[2] = bad
        with pytest.raises(BadSample) as err:
            Recording.from_raw(t, SERVOS, ticks, load=load, voltage=volts)
        assert (err.value.index, err.value.field) == (2, "load[0]")
        rec = Recording.from_raw(
            t, SERVOS, ticks, load=load, voltage=volts, on_bad="drop"
        )
        np.testing.assert_array_equal(rec.t, t[[0, 1, 3, 4]])
        ((index, name, _),) = rec.raw["dropped"]
        assert (index, name) == (2, "load[0]")


def test_from_raw_register_above_2047_is_reported():
    t, ticks, _ = _raw(2)
    with pytest.raises(BadSample, match="2048"):
        Recording.from_raw(t, SERVOS, ticks, load_register=[[2048, 0], [0, 0]])


@pytest.mark.parametrize(
    "t", [[0.0, 0.02, 0.01, 0.03, 0.04], [0.0, 0.02, 0.02, 0.03, 0.04]]
)
def test_time_going_backwards_or_repeated(t):
    _, ticks, load = _raw()
    with pytest.raises(BadSample) as err:
        Recording(t, np.zeros((5, 2)), np.zeros((5, 2)))
    assert (err.value.index, err.value.field) == (2, "t")
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, on_bad="drop")
    assert len(rec) == 4 and (np.diff(rec.t) > 0).all()


@pytest.mark.parametrize("field", ["q", "tau"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_sample_names_index_and_field(field, bad):
    data = {"q": np.zeros((4, 2)), "tau": np.zeros((4, 2))}
    data[field][3, 1] = bad
    with pytest.raises(BadSample) as err:
        Recording(np.arange(4.0), **data)
    assert (err.value.index, err.value.field) == (3, field)


def test_missing_joint_is_a_shape_error():
    with pytest.raises(BadShape, match="tau"):
        Recording(np.arange(4.0), np.zeros((4, 2)), np.zeros((4, 1)))
    t, ticks, load = _raw()
    with pytest.raises(BadShape, match="position_ticks"):
        Recording.from_raw(t, SERVOS, ticks[:, :1], load=load)


def test_base_motion_columns_and_constant_base():
    base = BaseMotion.tilted(0.1, -0.2)
    rec = Recording(np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 2)), base=base)
    assert rec.base_motion(2) == base
    assert (
        Recording(np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 2))).base_motion(0)
        == BaseMotion.hover()
    )
    rows = np.tile(base.as_vector(), (3, 1))
    rows[1, 3] = 3.0  # quaternion far from unit
    with pytest.raises(BadSample) as err:
        Recording(np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 2)), base=rows)
    assert (err.value.index, err.value.field) == (1, "base")


def test_slicing_by_time_keeps_every_column(tmp_path):
    t, ticks, load = _raw(10)
    rec = Recording.from_raw(
        t,
        SERVOS,
        ticks,
        load=load,
        truth={"mass": np.linspace(0, 1, 10)},
        base=BaseMotion.tilted(0.0, 0.1),
    )
    part = rec.between(0.04, 0.1)
    np.testing.assert_allclose(part.t, [0.04, 0.06, 0.08])
    np.testing.assert_allclose(part.truth["mass"], rec.truth["mass"][2:5])
    np.testing.assert_array_equal(part.raw["position_ticks"], ticks[2:5])
    assert part.base.shape == (3, 13)


def test_save_and_load_round_trip(tmp_path):
    t, ticks, load = _raw(6)
    rec = Recording.from_raw(
        t, SERVOS, ticks, load=load, truth={"mass": np.full(6, 0.2)}, v=np.ones((6, 2))
    )
    rec.save(tmp_path / "run.npz")
    back = Recording.load(tmp_path / "run.npz")
    for name in ("t", "q", "tau", "v", "saturated"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    np.testing.assert_array_equal(back.truth["mass"], rec.truth["mass"])
    np.testing.assert_array_equal(back.raw["position_ticks"], ticks)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(RecordingFileError, match="unknown array 'x'"):
        Recording.load(tmp_path / "other.npz")


def test_from_raw_speed_gives_velocity_and_acceleration():
    t, ticks, load = _raw(4)
    speed = np.array([[0, 0], [10, 1024 + 20], [30, 1024 + 20], [30, 0]])
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, speed_register=speed)
    np.testing.assert_allclose(rec.v[:, 0], MX28.speed_register_to_rad_s(speed[:, 0]))
    np.testing.assert_allclose(rec.v[:, 1], AX18A.speed_register_to_rad_s(speed[:, 1]))
    # the backward difference of the speed, 0 at the first sample
    np.testing.assert_allclose(rec.a[1:], np.diff(rec.v, axis=0) / 0.02)
    np.testing.assert_array_equal(rec.a[0], 0.0)
    np.testing.assert_array_equal(rec.raw["speed_register"], speed)
    bad = speed.copy()
    bad[2, 1] = 4000
    with pytest.raises(BadSample, match="speed_register"):
        Recording.from_raw(t, SERVOS, ticks, load=load, speed_register=bad)


def test_a_selection_keeps_the_whole_drop_report():
    # 6 samples, 3 dropped: the report has as many rows as the recording has
    # samples, the case a selection once sliced like a per-sample array
    t, ticks, load = _raw(6)
    t = t.copy()
    t[[1, 3, 5]] = np.nan
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, on_bad="drop")
    assert len(rec) == len(rec.raw["dropped"]) == 3
    part = rec.select([0, 2])
    assert [i for i, _, _ in part.raw["dropped"]] == [1, 3, 5]
    np.testing.assert_array_equal(
        part.raw["position_ticks"], rec.raw["position_ticks"][[0, 2]]
    )


def test_several_bad_times_are_all_dropped_and_named_by_their_index():
    t, ticks, load = _raw(12)
    t = t.copy()
    t[[5, 9]] = np.nan
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, on_bad="drop")
    assert len(rec) == 10
    assert [(i, field) for i, field, _ in rec.raw["dropped"]] == [(5, "t"), (9, "t")]
    with pytest.raises(BadSample) as err:
        Recording.from_raw(t, SERVOS, ticks, load=load)
    assert (err.value.index, err.value.field) == (5, "t")


def test_decoding_is_the_servo_conversion_column_by_column():
    rng = np.random.default_rng(2)
    n = 200
    t = np.arange(n) * 0.02
    ticks = np.column_stack([rng.integers(0, 4096, n), rng.integers(0, 1024, n)])
    register = rng.integers(0, 2048, (n, 2))
    rec = Recording.from_raw(t, SERVOS, ticks, load_register=register, voltage=11.1)
    for j, servo in enumerate(SERVOS):
        np.testing.assert_array_equal(rec.q[:, j], servo.ticks_to_rad(ticks[:, j]))
        fraction = servo.load_register_to_fraction(register[:, j])
        np.testing.assert_array_equal(
            rec.tau[:, j], servo.fraction_to_torque(fraction, 11.1)
        )


def test_last_motion_is_the_schmitt_trigger_and_survives_save_and_select(tmp_path):
    # a random walk of flicker and steps past the 6 mrad threshold
    rng = np.random.default_rng(5)
    steps = rng.choice([0.0, 0.002, -0.002, 0.007, -0.007], (200, 2))
    q = np.cumsum(steps, axis=0)
    rec = Recording(np.arange(200) * 0.02, q, np.zeros((200, 2)))
    expected = motion_signs(q)[0]
    assert (expected == 1).any() and (expected == -1).any()  # moves both ways
    np.testing.assert_array_equal(rec.last_motion, expected)
    # a selection keeps each sample's direction, though it no longer sees
    # the motion that set it; a saved recording keeps it too
    part = rec.select(np.arange(100, 200))
    np.testing.assert_array_equal(part.last_motion, expected[100:])
    part.save(tmp_path / "part.npz")
    np.testing.assert_array_equal(
        Recording.load(tmp_path / "part.npz").last_motion, expected[100:]
    )


def test_a_saved_recording_keeps_its_drop_report(tmp_path):
    t, ticks, load = _raw(12)
    t = t.copy()
    t[[5, 9]] = np.nan
    rec = Recording.from_raw(t, SERVOS, ticks, load=load, on_bad="drop")
    rec.save(tmp_path / "run.npz")
    back = Recording.load(tmp_path / "run.npz")
    assert [tuple(row) for row in back.raw["dropped"]] == [
        tuple(row) for row in rec.raw["dropped"]
    ]
    assert [i for i, _, _ in back.raw["dropped"]] == [5, 9]
    # a clean recording's report is empty, and stays so
    t, ticks, load = _raw(4)
    clean = Recording.from_raw(t, SERVOS, ticks, load=load, on_bad="drop")
    clean.save(tmp_path / "clean.npz")
    assert Recording.load(tmp_path / "clean.npz").raw["dropped"].shape == (0, 3)


def test_a_raw_column_of_python_objects_is_refused_not_dropped(tmp_path):
    t, ticks, load = _raw(3)
    rec = Recording.from_raw(t, SERVOS, ticks, load=load)
    odd = Recording(rec.t, rec.q, rec.tau, raw={"note": np.array(["a", None, 1])})
    with pytest.raises(BadShape, match="note"):
        odd.save(tmp_path / "odd.npz")
    assert not (tmp_path / "odd.npz").exists()
