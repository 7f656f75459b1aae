"""The UAV FMU as an importer sees it (fmpy, FMI 2.0 and 3.0).

The model itself is checked against an independent numpy twin in
test_uav_model.py; here: the FMU validates, hovers at thrust = weight, and a
hanging arm's weight fed forward as payload_mass sags it far less than the
same weight unannounced (the reason the estimate is fed forward).
"""

from __future__ import annotations

import pytest
from fmpy.validation import validate_fmu

from cosim.fmu import UavParameters, export_uav_fmu
from cosim.fmu.fmu_slave import FmuSlave

pytestmark = pytest.mark.slow  # compiles an FMU per version

G = 9.81


@pytest.fixture(scope="module", params=[2, 3])
def uav_path(request, tmp_path_factory):
    path = tmp_path_factory.mktemp(f"uav{request.param}") / "uav.fmu"
    return export_uav_fmu(path, fmi_version=request.param)


def _fly(path, seconds, h=0.002, **inputs):
    uav = FmuSlave(path)
    z0 = uav.get(["position[3]"])[0]
    uav.set(inputs)
    low = 0.0
    for k in range(round(seconds / h)):
        assert uav.step(k * h, h) == 0
        low = min(low, uav.get(["position[3]"])[0] - z0)
    out = uav.get(["position[3]", *(f"thrust[{i}]" for i in range(1, 5))])
    uav.close()
    return out[0] - z0, out[1:], low


def test_validation_reports_nothing(uav_path):
    assert validate_fmu(str(uav_path)) == []


def test_hovers_at_thrust_equal_to_weight(uav_path):
    dz, thrust, low = _fly(uav_path, 2.0)
    mass = UavParameters().mass
    assert thrust.sum() == pytest.approx(mass * G, rel=1e-9)
    assert abs(dz) < 1e-9 and abs(low) < 1e-9


def test_feeding_the_arm_forward_cuts_the_sag(uav_path):
    weight = 0.3 * G  # [N] an arm and payload of 0.3 kg hanging at the mount
    wrench = {f"wrench[{i}]": 0.0 for i in range(1, 7)}
    wrench["wrench[3]"] = -weight
    _, _, sag_unknown = _fly(uav_path, 3.0, **wrench)
    _, thrust, sag_known = _fly(uav_path, 3.0, payload_mass=0.3, **wrench)
    assert sag_unknown < -0.05  # the controller learns the weight late
    assert abs(sag_known) < abs(sag_unknown) / 3
    mass = UavParameters().mass
    assert thrust.sum() == pytest.approx((mass + 0.3) * G, rel=1e-3)
