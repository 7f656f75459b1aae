"""The closed loop as one Drake Diagram (cosim.drake_loop) against the master.

The Diagram exchanges what the master exchanges, in the same order, through
ports and event offsets instead of calls: so it must give the master's
numbers bit for bit, whatever is fed forward, for skyscale's UAV and for a
position-only one coupled at twice the arm's step.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from stand_in_uav import build_stand_in_uav

from cosim import Scenario, Stage
from cosim.drake_loop import run_diagram
from cosim.exceptions import ScenarioError
from cosim.fmu import export_uav_fmu
from cosim.fmu.closed_loop import grasp_scenario, uav_coupling
from cosim.fmu.master import run_cosimulation
from cosim.fmu.uav_coupling import UavCoupling

pytestmark = pytest.mark.slow  # FMUs compiled, seconds of co-simulation


def _assert_same(master, diagram):
    assert master.uav.keys() == diagram.uav.keys()
    for key, value in master.uav.items():
        np.testing.assert_array_equal(diagram.uav[key], value, err_msg=key)
    assert master.estimates.keys() == diagram.estimates.keys()
    for key, value in master.estimates.items():
        np.testing.assert_array_equal(diagram.estimates[key], value, err_msg=key)
    for key in ("t", "q", "tau", "v"):
        np.testing.assert_array_equal(
            getattr(diagram.recording, key), getattr(master.recording, key)
        )


@pytest.fixture(scope="module")
def uav_fmu(tmp_path_factory):
    return export_uav_fmu(tmp_path_factory.mktemp("uav") / "uav.fmu")


@pytest.mark.parametrize("fed", ["estimate", "arm"])
def test_the_diagram_flies_as_the_master_with_the_estimator_in_the_loop(uav_fmu, fed):
    scenario = grasp_scenario(0.3, hover=0.6, held=0.6)
    options = {"feed_forward": fed, "seed": 4}
    master = run_cosimulation(
        scenario, uav_coupling(uav_fmu), estimator="fmu", **options
    )
    diagram = run_diagram(scenario, uav_coupling(uav_fmu), estimator=True, **options)
    _assert_same(master, diagram)
    # a run that did something: the grasp pulled the UAV down, the
    # estimator answered every read
    z = master.uav["position"][:, 2]
    assert z.min() < z[0] - 0.01
    assert len(master.estimates["mass"]) == len(master.recording)


def test_a_position_only_uav_at_twice_the_arm_step(tmp_path):
    path = build_stand_in_uav(tmp_path / "point_uav.fmu")
    coupling = UavCoupling(
        str(path),
        motion={"position": ["pos_x", "pos_y", "pos_z"]},
        inputs={"wrench": [f"wrench[{i}]" for i in range(1, 7)]},
        constants={"sp_x": 0.0, "sp_y": 0.0},
        tables={"sp_z": [[-1.0, 1.0], [0.3, 1.05]]},  # a step up mid-run
        parameters={"sp_z": 1.0},
        step=0.004,
    )
    scenario = Scenario("hover", (Stage("hold", 1.0, (45.0, 45.0), 0.2),))
    master = run_cosimulation(scenario, coupling, estimator=None)
    diagram = run_diagram(scenario, coupling, estimator=False)
    _assert_same(master, diagram)
    # the table's setpoint reached the FMU: against a flat one, the PD's
    # critically damped (ω = 4 rad/s) rise over 0.7 s, 1 − (1 + ωt)e^(−ωt)
    # = 0.77 of the 5 cm step
    flat = replace(coupling, tables={"sp_z": [[-1.0, 1.0]]})
    z_flat = run_cosimulation(scenario, flat, estimator=None).uav["position"][:, 2]
    rise = master.uav["position"][-1, 2] - z_flat[-1]
    assert rise == pytest.approx(0.77 * 0.05, rel=0.1)


def test_the_diagram_refuses_what_the_master_refuses(uav_fmu):
    scenario = grasp_scenario(0.3, hover=0.2, held=0.2)
    with pytest.raises(ScenarioError, match="uav"):
        run_diagram(scenario)
    with pytest.raises(ScenarioError, match="feed_forward"):
        run_diagram(scenario, uav_coupling(uav_fmu), feed_forward="guess")
    with pytest.raises(ScenarioError, match="needs an estimator"):
        run_diagram(
            scenario, uav_coupling(uav_fmu), estimator=False, feed_forward="valid"
        )
