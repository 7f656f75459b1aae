"""ROS bags through estimator.read_bag: ROS 1 and ROS 2, JointState,
MotorStateList, Imu, and the bad bags a user hands over.

The bags are written here with rosbags' own writers and typestores (no ROS
install), from known motion, so that what is read back can be held to it.
"""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from dynamics import BaseMotion
from dynamics.servo import MX28, XM430
from estimator import LogError, read_bag
from estimator.bag_reader import DYNAMIXEL_MSGS

N, RATE = 200, 50.0  # messages, [Hz]
T0 = 1_700_000_000  # header stamps [s] (epoch-like)


def _store(ros1: bool):
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = {}
    for name, text in DYNAMIXEL_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _angles(k):
    t = k / RATE
    return np.array(
        [0.4 * np.sin(2 * np.pi * 0.5 * t), 0.2 * np.cos(2 * np.pi * 0.3 * t)]
    )


def write_bag(path, ros1=False, *, stamps=None, names=("joint1", "joint2"), imu=True):
    """A bag of JointState (effort: current [A]), MotorStateList and Imu."""
    ts = _store(ros1)
    types = ts.types
    header, time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    joint_state = types["sensor_msgs/msg/JointState"]
    motor, motors = (
        types["dynamixel_msgs/msg/MotorState"],
        types["dynamixel_msgs/msg/MotorStateList"],
    )
    imu_msg, quat, vec = (
        types["sensor_msgs/msg/Imu"],
        types["geometry_msgs/msg/Quaternion"],
        types["geometry_msgs/msg/Vector3"],
    )
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    stamps = (T0 + np.arange(N) / RATE) if stamps is None else stamps
    tilt = BaseMotion.tilted(0.1, 0.0)
    cov = np.zeros(9)
    with Writer1(path) if ros1 else Writer2(path, version=9) as writer:
        conns = {
            "/joint_states": writer.add_connection(
                "/joint_states", joint_state.__msgtype__, typestore=ts
            ),
            "/motor_states": writer.add_connection(
                "/motor_states", motors.__msgtype__, typestore=ts
            ),
        }
        if imu:
            conns["/imu"] = writer.add_connection(
                "/imu", imu_msg.__msgtype__, typestore=ts
            )
        for k, stamp in enumerate(stamps):
            sec, nsec = int(stamp), round((stamp - int(stamp)) * 1e9)
            h = {"stamp": time(sec=sec, nanosec=nsec), "frame_id": ""}
            hdr = header(seq=k, **h) if ros1 else header(**h)
            q = _angles(k)
            msg = joint_state(
                header=hdr,
                name=list(names),
                position=q,
                velocity=np.zeros(0),
                effort=np.array([0.3, -0.1]),
            )
            bag_time = int(stamp * 1e9)
            writer.write(
                conns["/joint_states"],
                bag_time,
                serialize(msg, joint_state.__msgtype__),
            )
            ticks = MX28.rad_to_ticks(q)
            states = [
                motor(
                    timestamp=stamp,
                    id=i + 1,
                    goal=0,
                    position=int(ticks[i]),
                    error=0,
                    speed=0,
                    load=0.25,
                    voltage=12.0,
                    temperature=30,
                    moving=False,
                )
                for i in range(2)
            ]
            writer.write(
                conns["/motor_states"],
                bag_time,
                serialize(motors(motor_states=states), motors.__msgtype__),
            )
            if imu:
                x, y, z, w = tilt.orientation_xyzw
                g = tilt.rotation.T @ np.array([0, 0, 9.81])  # at rest: it reads +g up
                m = imu_msg(
                    header=hdr,
                    orientation=quat(x=x, y=y, z=z, w=w),
                    orientation_covariance=cov,
                    angular_velocity=vec(x=0.0, y=0.0, z=0.0),
                    angular_velocity_covariance=cov,
                    linear_acceleration=vec(x=g[0], y=g[1], z=g[2]),
                    linear_acceleration_covariance=cov,
                )
                writer.write(conns["/imu"], bag_time, serialize(m, imu_msg.__msgtype__))
    return path


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_joint_states_and_imu_read_back(tmp_path, ros1):
    path = write_bag(tmp_path / ("run.bag" if ros1 else "run"), ros1)
    rec = read_bag(
        path,
        ["XM430", "XM430"],
        ["joint1", "joint2"],
        joint_topic="/joint_states",
        imu_topic="/imu",
        effort="current",
    )
    assert len(rec) == N
    np.testing.assert_allclose(rec.t, np.arange(N) / RATE, atol=1e-6)  # ns stamps
    np.testing.assert_allclose(rec.q, [_angles(k) for k in range(N)])
    np.testing.assert_allclose(
        rec.tau[0], XM430.torque_constant * np.array([0.3, -0.1])
    )
    # the speed derived from the angles: the sines' own away from the ends
    v_true = 0.4 * np.pi * np.cos(2 * np.pi * 0.5 * rec.t)
    inner = slice(20, -20)
    assert np.abs(rec.v[inner, 0] - v_true[inner]).max() < 0.01
    # the IMU at rest, tilted 0.1 rad: the mount's attitude, no acceleration
    base = rec.base_vectors()
    np.testing.assert_allclose(
        base[:, :4],
        np.tile(BaseMotion.tilted(0.1, 0).orientation_xyzw, (N, 1)),
        atol=1e-9,
    )
    np.testing.assert_allclose(base[:, 10:], 0.0, atol=1e-9)


def test_motor_state_lists_decode_ticks_and_load(tmp_path):
    path = write_bag(tmp_path / "run.bag", ros1=True, imu=False)
    rec = read_bag(path, ["MX-28", "MX-28"], [1, 2], motor_topic="/motor_states")
    tick = np.radians(MX28.deg_per_tick)
    np.testing.assert_allclose(
        rec.q, [_angles(k) for k in range(N)], atol=tick / 2 + 1e-12
    )
    np.testing.assert_allclose(
        rec.tau, 0.25 * 2.5
    )  # a quarter of the 12 V stall torque


def test_bad_bags_are_named(tmp_path):
    path = write_bag(tmp_path / "run.bag", ros1=True, imu=False)
    args = (["XM430", "XM430"], ["joint1", "joint2"])
    with pytest.raises(LogError, match="no such topic") as err:
        read_bag(path, *args, joint_topic="/joints")
    assert "/joint_states" in str(err.value)  # what the bag has
    with pytest.raises(LogError, match="message 0: no joint 'elbow'"):
        read_bag(
            path, ["XM430", "XM430"], ["joint1", "elbow"], joint_topic="/joint_states"
        )
    with pytest.raises(LogError, match="no motor id 3"):
        read_bag(path, ["MX-28", "MX-28"], [1, 3], motor_topic="/motor_states")
    with pytest.raises(LogError, match="exactly one of joint_topic, motor_topic"):
        read_bag(path, *args)
    truncated = tmp_path / "cut.bag"
    truncated.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(LogError, match="cannot be read as a bag") as err:
        read_bag(truncated, *args, joint_topic="/joint_states")
    assert "cut.bag" in str(err.value)
    with pytest.raises(LogError, match="does not exist"):
        read_bag(tmp_path / "none.bag", *args, joint_topic="/joint_states")


def test_stamps_that_go_back_are_named(tmp_path):
    stamps = T0 + np.arange(N) / RATE
    stamps[50] = stamps[48]  # a message stamped before its predecessor
    path = write_bag(tmp_path / "back", stamps=stamps, imu=False)
    with pytest.raises(LogError, match=r"message \d+: time .* not after"):
        read_bag(
            path,
            ["XM430", "XM430"],
            ["joint1", "joint2"],
            joint_topic="/joint_states",
            effort="current",
        )
