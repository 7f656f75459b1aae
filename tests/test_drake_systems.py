"""FMUs as Drake systems (cosim.drake_systems) against the FMUs stepped directly.

A Drake Simulator running an FmuSystem must step the FMU exactly as a
master does: the same doStep calls with the same inputs, so the same
numbers bit for bit (both run the same binary).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cosim.drake_systems import EstimatorSystem, FmuSystem
from cosim.fmu import export_uav_fmu
from cosim.fmu.fmu_slave import FmuSlave
from dynamics import ArmModel, Payload

pytestmark = pytest.mark.slow  # each test compiles an FMU

STEP = 0.002  # [s]
WEIGHT = (0.0, 0.0, -0.3 * 9.81, 0.0, 0.02, 0.0)  # the arm on the mount [N, N·m]


def _names(group, n):
    return [f"{group}[{i}]" for i in range(1, n + 1)]


def test_a_uav_fmu_system_in_a_diagram_steps_as_the_fmu_itself(tmp_path):
    path = export_uav_fmu(tmp_path / "uav.fmu")
    outputs = {"position": _names("position", 3), "quat": _names("quat", 4)}
    builder = DiagramBuilder()
    uav = builder.AddSystem(
        FmuSystem(path, {"wrench": _names("wrench", 6)}, outputs, STEP)
    )
    source = builder.AddSystem(ConstantVectorSource(np.array(WEIGHT)))
    builder.Connect(source.get_output_port(), uav.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = uav.GetMyContextFromRoot(simulator.get_mutable_context())
    drake_rows = []
    for n in range(1, 251):
        simulator.AdvanceTo(n * STEP)
        drake_rows.append(uav.GetOutputPort("position").Eval(context).copy())
    uav.close()
    with FmuSlave(path) as direct:
        direct.set(_names("wrench", 6), WEIGHT)
        direct_rows = []
        for n in range(250):
            direct.step(n * STEP, STEP)
            direct_rows.append(direct.get(outputs["position"]))
    np.testing.assert_array_equal(np.array(drake_rows), np.array(direct_rows))
    assert drake_rows[-1][2] < drake_rows[0][2]  # the weight pulls it down


def test_the_estimator_system_steps_as_the_online_estimator():
    from estimator import OnlineEstimator

    arm = ArmModel.from_urdf()
    period = 0.02
    system = EstimatorSystem(arm, period=period, noise_std=0.005)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    python = OnlineEstimator(arm, noise_std=0.005)
    rng = np.random.default_rng(4)
    base = np.array([0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    compared = 0
    for k in range(150):
        q = np.radians([45, 45] if k < 75 else [30, 60])
        tau = arm.joint_torques(q, payload=Payload(0.2)) + rng.normal(0, 0.005, 2)
        for name, value in (("q", q), ("tau", tau), ("v", [0, 0]), ("a", [0, 0])):
            system.GetInputPort(name).FixValue(context, np.asarray(value, float))
        system.GetInputPort("base").FixValue(context, base)
        # the update at t = k·period takes this sample
        simulator.AdvanceTo((k + 1) * period)
        got = system.GetOutputPort("estimate").Eval(context)
        want = python.update(k * period, q, tau)
        if np.isfinite(want.mass):
            np.testing.assert_allclose(got[0], want.mass, rtol=1e-9)
            compared += 1
        assert got[8] == float(want.valid)
    system.close()
    assert compared > 100
    assert abs(got[0] - 0.2) < 0.01
