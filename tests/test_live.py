"""skyscale live against an emulated servo bus (tests/servo_emulator.py).

The SDK talks to a pseudo-terminal that answers Dynamixel packets from
control tables (protocol 1.0 and 2.0): no mock of the SDK. The servos read
what the paper's arm with a payload at POS(45, 45) would make them read, so
the online estimator must weigh it; then the bus misbehaves: corrupted
checksums, a servo that stops answering.
"""

from __future__ import annotations

import numpy as np
import pytest
from servo_emulator import ServoEmulator, protocol1_table, protocol2_table

from cosim.cli import main
from dynamics import ArmModel, Payload
from dynamics.servo import AX18A, MX28, XM430
from estimator import Recording
from estimator.live import run_live
from estimator.servo_bus import BusError, ServoBus

POSE = np.radians([45.0, 45.0])
MASS = 0.3  # [kg]
# the Present Load's step: 1/1024 of the stall torque (2.5 and 1.8 N·m)
NOISE = 2.5 / 1024  # [N·m]


@pytest.fixture(scope="module")
def arm():
    return ArmModel.from_urdf()


def _paper_tables(arm):
    tau = arm.joint_torques(POSE, payload=Payload(MASS))
    tables = {}
    for servo_id, spec, angle, torque in zip(
        (1, 2), (MX28, AX18A), POSE, tau, strict=True
    ):
        load = spec.fraction_to_load_register(spec.torque_to_fraction(torque, 12.0))
        tables[servo_id] = protocol1_table(
            int(spec.rad_to_ticks(angle)), 0, int(load), 12.0
        )
    return tables


def test_the_estimator_weighs_what_the_emulated_servos_read(arm, tmp_path):
    with ServoEmulator(1, _paper_tables(arm)) as bus_emulator:
        with ServoBus(bus_emulator.device, ["MX-28", "AX-18A"], [1, 2]) as bus:
            run = run_live(
                bus,
                arm,
                rate=200.0,
                reads=40,
                log=tmp_path / "live.npz",
                noise_std=NOISE,
                com=(0.0, 0.0, 0.0),
            )
    last = run.estimates[-1]
    assert last.valid
    # the registers' rounding (half a step of each) is all that differs
    assert abs(last.mass - MASS) <= 3 * last.mass_std + 0.005
    saved = Recording.load(tmp_path / "live.npz")
    assert len(saved) == 40
    np.testing.assert_allclose(saved.q[0], POSE, atol=np.radians(0.3))


def test_a_servo_that_stops_answering_makes_the_estimate_invalid_and_is_logged(
    arm, tmp_path
):
    with ServoEmulator(
        1, _paper_tables(arm), corrupt_every=7, silent_after={2: 30}
    ) as emu:
        with ServoBus(emu.device, ["MX-28", "AX-18A"], [1, 2]) as bus:
            run = run_live(
                bus,
                arm,
                rate=200.0,
                reads=45,
                log=tmp_path / "live.npz",
                noise_std=NOISE,
                com=(0.0, 0.0, 0.0),
            )
    complete = [s.complete for s in run.samples]
    assert not all(complete[:30])  # the corrupted checksums
    assert not any(complete[32:])  # servo 2 silent
    assert not any(
        e.valid for e, ok in zip(run.estimates, complete, strict=True) if not ok
    )
    assert not run.estimates[-1].valid
    # every read is in the log: the complete ones as samples, the rest listed
    saved = Recording.load(tmp_path / "live.npz")
    dropped = saved.raw["dropped"]
    assert len(saved) + len(dropped) == 45
    assert any("no status packet" in str(row[2]) for row in dropped)
    assert any("Incorrect status packet" in str(row[2]) for row in dropped)


def test_protocol_2_servos_read_their_current(arm):
    table = protocol2_table(2048 + 512, -20, -150, 300, 12.0)
    with (
        ServoEmulator(2, {7: table}) as emu,
        ServoBus(emu.device, ["XM430"], [7]) as bus,
    ):
        sample = bus.read()
    assert sample.complete
    assert sample.ticks[0] == 2048 + 512 and sample.speed[0] == -20
    assert sample.torque[0] == -150  # Present Current, the XM430's reading
    assert XM430.current_register_to_amps(sample.torque[0]) == pytest.approx(-0.4035)


def test_bus_errors_are_named(arm):
    with pytest.raises(BusError, match="/dev/nonexistent-skyscale"):
        ServoBus("/dev/nonexistent-skyscale", ["MX-28"], [1])
    with ServoEmulator(1, {}) as emu:
        with pytest.raises(ValueError, match="one bus, one protocol"):
            ServoBus(emu.device, ["MX-28", "XM430"], [1, 2])
        with pytest.raises(ValueError, match="servo id 300"):
            ServoBus(emu.device, ["MX-28"], [300])


def test_skyscale_live_prints_and_logs(arm, tmp_path, capsys):
    with ServoEmulator(1, _paper_tables(arm)) as emu:
        argv = [
            "live",
            "--port",
            emu.device,
            "--servos",
            "mx-28,ax-18a",
            "--ids",
            "1,2",
        ]
        argv += ["--reads", "15", "--rate", "200", "--com", "0,0,0"]
        argv += ["--log", str(tmp_path / "run.npz")]
        assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("mass") == 15 and "wrote" in out
    assert (
        main(["live", "--port", "/dev/none", "--servos", "MX-28", "--ids", "1,2"]) == 2
    )
    assert "--ids" in capsys.readouterr().err
