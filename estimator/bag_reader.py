"""ROS 1 and ROS 2 bags to a :class:`~estimator.Recording`: :func:`read_bag`.

Read with ``rosbags`` (no ROS install): ``.bag`` files (ROS 1) and ROS 2 bag
folders (sqlite3 or mcap). The joints come from one of

* ``sensor_msgs/JointState`` (``joint_topic``): ``position`` [rad],
  ``velocity`` [rad/s] where filled, ``effort`` as ``effort`` says: a torque
  [N·m] already (``"torque"``), a current [A] (``"current"``: k_t · I), a
  load fraction (``"load"``: of the stall torque) or a PWM duty (``"pwm"``);
* ``dynamixel_msgs/MotorStateList`` (``motor_topic``, the ``dynamixel_motor``
  driver's; its types are registered here from their ``.msg`` text):
  Present Position ticks, Present Speed, ``load`` (a fraction of stall
  torque) and ``voltage`` per motor, in the order of ``joints`` (motor ids).

``sensor_msgs/Imu`` (``imu_topic``) gives the UAV's motion: its orientation,
angular velocity and specific force (:meth:`dynamics.BaseMotion.from_imu`,
the IMU's axes taken as the mount's), interpolated linearly onto the joint
samples' times (the quaternion normalised after), its angular acceleration
the zero-phase filtered derivative of its angular velocity
(:func:`estimator.log_reader.derivative`). Joint samples outside the IMU's
time span are left out (and counted in ``raw["outside_imu"]``).

Times are the messages' header stamps where set, else the bag's receive
times, from the first joint sample. Bad input (a topic that is not there, a
joint missing from a message, a truncated bag, non-increasing times, a
register value out of range) raises :class:`~estimator.exceptions.LogError`
naming the file, the topic and the message.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dynamics import BaseMotion
from dynamics.exceptions import DynamicsError
from dynamics.servo import ServoSpec, servo_specs

from .exceptions import LogError
from .log_reader import CUTOFF, derivative
from .recording import Recording

#: ``dynamixel_msgs`` (the ``dynamixel_motor`` driver's messages), as .msg text.
DYNAMIXEL_MSGS = {
    "dynamixel_msgs/msg/MotorState": (
        "float64 timestamp\nint32 id\nint32 goal\nint32 position\nint32 error\n"
        "int32 speed\nfloat64 load\nfloat64 voltage\nint32 temperature\n"
        "bool moving\n"
    ),
    "dynamixel_msgs/msg/MotorStateList": "dynamixel_msgs/MotorState[] motor_states\n",
}
#: What a JointState's ``effort`` may hold.
EFFORTS = ("torque", "current", "load", "pwm")


def read_bag(
    path: str | Path,
    servos: Sequence[ServoSpec | str],
    joints: Sequence[str | int],
    *,
    joint_topic: str | None = None,
    motor_topic: str | None = None,
    imu_topic: str | None = None,
    effort: str = "torque",
    voltage: float | None = None,
    derive: bool = True,
    cutoff: float = CUTOFF,
) -> Recording:
    """Read a ROS bag (module doc) as a :class:`Recording`.

    Args:
        path: A ROS 1 ``.bag`` file or a ROS 2 bag folder.
        servos: Each joint's servo (names or specs), in the arm's order.
        joints: The arm's joints in its order: JointState names, or the
            motors' ids for a MotorStateList.
        joint_topic: A ``sensor_msgs/JointState`` topic; or
        motor_topic: a ``dynamixel_msgs/MotorStateList`` topic.
        imu_topic: A ``sensor_msgs/Imu`` topic for the UAV's motion.
        effort: What JointState's effort holds (:data:`EFFORTS`).
        voltage: The supply [V] for a load or PWM effort (default: the
            servo's rated voltage; a MotorStateList carries its own).
        derive: Compute a missing speed and the acceleration
            (:func:`~estimator.log_reader.derivative`, at ``cutoff`` [Hz]).

    Raises:
        LogError: The bag, a topic, a message or a value is wrong (named).
    """
    path = Path(path)
    try:
        specs = servo_specs(servos)
    except DynamicsError as exc:
        raise LogError(path, "servos", str(exc)) from exc
    if len(specs) != len(joints):
        raise LogError(path, "joints", f"{len(joints)} joints for {len(specs)} servos")
    if (joint_topic is None) == (motor_topic is None):
        raise LogError(path, "topics", "give exactly one of joint_topic, motor_topic")
    if effort not in EFFORTS:
        raise LogError(path, "effort", f"{effort!r}: one of {', '.join(EFFORTS)}")
    topics = [t for t in (joint_topic, motor_topic, imu_topic) if t is not None]
    messages = _read_messages(path, topics)
    if joint_topic is not None:
        t, q, v, tau, raw, saturated = _joint_states(
            path, joint_topic, messages[joint_topic], specs, joints, effort, voltage
        )
    else:
        t, q, v, tau, raw, saturated = _motor_states(
            path, motor_topic, messages[motor_topic], specs, joints
        )
    topic = joint_topic or motor_topic
    step = np.diff(t)
    if (step <= 0).any():
        k = int(np.flatnonzero(step <= 0)[0]) + 1
        reason = f"message {k}: time {float(t[k])!r} s not after {float(t[k - 1])!r} s"
        raise LogError(path, topic, reason)
    if derive:
        if v is None:
            v = derivative(t, q, cutoff)
        a = derivative(t, v, cutoff)
    else:
        a = None
    if effort != "torque" and joint_topic is not None:
        if effort == "pwm" and v is None:
            raise LogError(path, topic, "a PWM effort needs the speed (derive=True)")
        speed = np.zeros_like(tau) if v is None else v
        try:
            for j, s in enumerate(specs):
                saturated[:, j] = s.reading_saturated(effort, tau[:, j])
                tau[:, j] = s.reading_torque(
                    effort, tau[:, j], speed[:, j], raw["voltage"]
                )
        except DynamicsError as exc:
            raise LogError(path, topic, f"effort: {exc}") from exc
    base = None
    if imu_topic is not None:
        keep, base = _imu_base(path, imu_topic, messages[imu_topic], t, cutoff)
        raw["outside_imu"] = np.array([int((~keep).sum())])
        pick = np.flatnonzero(keep)
        t, q, tau, saturated = t[pick], q[pick], tau[pick], saturated[pick]
        v = None if v is None else v[pick]
        a = None if a is None else a[pick]
        raw = {k: (x[pick] if len(x) == len(keep) else x) for k, x in raw.items()}
    t0 = t[0] if len(t) else 0.0
    return Recording(
        t=t - t0, q=q, tau=tau, v=v, a=a, base=base, raw=raw, saturated=saturated
    )


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in DYNAMIXEL_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _read_messages(path: Path, topics: list[str]) -> dict[str, list]:
    """Topic → [(time [s], message)] in bag order."""
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise LogError(path, "file", "does not exist")
    out: dict[str, list] = {t: [] for t in topics}
    try:
        with AnyReader([path], default_typestore=_typestore()) as reader:
            present = {c.topic: c.msgtype for c in reader.connections}
            for topic in topics:
                if topic not in present:
                    listed = ", ".join(f"{k} ({v})" for k, v in sorted(present.items()))
                    raise LogError(path, topic, f"no such topic (the bag has {listed})")
            wanted = [c for c in reader.connections if c.topic in out]
            for conn, stamp, data in reader.messages(connections=wanted):
                msg = reader.deserialize(data, conn.msgtype)
                header = getattr(msg, "header", None)
                t = stamp * 1e-9
                if header is not None and (header.stamp.sec or header.stamp.nanosec):
                    t = header.stamp.sec + header.stamp.nanosec * 1e-9
                out[conn.topic].append((t, msg))
    except LogError:
        raise
    except Exception as exc:  # rosbags' ReaderError and its decoding errors
        raise LogError(path, "file", f"cannot be read as a bag ({exc})") from exc
    for topic, rows in out.items():
        if len(rows) < 2:
            raise LogError(path, topic, f"{len(rows)} messages: two or more needed")
    return out


def _joint_states(path, topic, rows, specs, joints, effort, voltage):
    nq = len(specs)
    n = len(rows)
    t = np.array([r[0] for r in rows])
    q, v, e = (np.zeros((n, nq)) for _ in range(3))
    has_v = True
    for k, (_, msg) in enumerate(rows):
        names = list(msg.name)
        for j, joint in enumerate(joints):
            if joint not in names:
                raise LogError(
                    path, topic, f"message {k}: no joint {joint!r} (has {names})"
                )
            i = names.index(joint)
            q[k, j] = msg.position[i]
            if len(msg.velocity) == len(names):
                v[k, j] = msg.velocity[i]
            else:
                has_v = False
            if len(msg.effort) != len(names):
                raise LogError(path, topic, f"message {k}: no effort for {joint!r}")
            e[k, j] = msg.effort[i]
    volts = np.full(n, specs[0].rated_voltage if voltage is None else float(voltage))
    raw = {"effort": e.copy(), "voltage": volts}
    # the effort as it is (a torque already), or a reading read_bag converts
    # once the speed is known (a PWM duty's back-EMF needs it)
    return t, q, (v if has_v else None), e, raw, np.zeros((n, nq), dtype=bool)


def _motor_states(path, topic, rows, specs, ids):
    nq = len(specs)
    n = len(rows)
    t = np.array([r[0] for r in rows])
    ticks, speed, load, volts = (np.zeros((n, nq)) for _ in range(4))
    for k, (_, msg) in enumerate(rows):
        by_id = {m.id: m for m in msg.motor_states}
        for j, motor in enumerate(ids):
            if motor not in by_id:
                reason = f"message {k}: no motor id {motor!r} (has {sorted(by_id)})"
                raise LogError(path, topic, reason)
            m = by_id[motor]
            ticks[k, j], speed[k, j] = m.position, m.speed
            load[k, j], volts[k, j] = m.load, m.voltage
    q, v, tau = (np.zeros((n, nq)) for _ in range(3))
    saturated = np.zeros((n, nq), dtype=bool)
    for j, s in enumerate(specs):
        try:
            q[:, j] = s.ticks_to_rad(ticks[:, j])
            # the driver publishes speed signed in register units
            v[:, j] = speed[:, j] * s.rpm_per_speed_unit * np.pi / 30
            fraction = s.ros_load_to_fraction(load[:, j])
            tau[:, j] = s.reading_torque("load", fraction, voltage=volts[:, j])
            saturated[:, j] = s.reading_saturated("load", fraction)
        except DynamicsError as exc:
            raise LogError(path, topic, f"motor {ids[j]!r}: {exc}") from exc
    raw = {"position_ticks": ticks, "load": load, "voltage": volts[:, 0]}
    return t, q, v, tau, raw, saturated


def _imu_base(path, topic, rows, t, cutoff):
    """Which joint samples the IMU spans, and the base rows (N, 13) there."""
    ti = np.array([r[0] for r in rows])
    if (np.diff(ti) <= 0).any():
        k = int(np.flatnonzero(np.diff(ti) <= 0)[0]) + 1
        raise LogError(path, topic, f"message {k}: time not after the previous")
    quat = np.array(
        [
            [m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w]
            for _, m in rows
        ]
    )
    omega = np.array(
        [
            [m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
            for _, m in rows
        ]
    )
    force = np.array(
        [
            [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z]
            for _, m in rows
        ]
    )
    # q and −q are one attitude: keep the sign continuous before interpolating
    for k in range(1, len(quat)):
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    alpha = derivative(ti, omega, cutoff)
    keep = (t >= ti[0]) & (t <= ti[-1])
    ts = t[keep]

    def at(x):
        return np.column_stack([np.interp(ts, ti, x[:, i]) for i in range(x.shape[1])])

    q_at = at(quat)
    q_at /= np.linalg.norm(q_at, axis=1, keepdims=True)
    rows_out = []
    for k, (qk, wk, fk, ak) in enumerate(
        zip(q_at, at(omega), at(force), at(alpha), strict=True)
    ):
        try:
            rows_out.append(BaseMotion.from_imu(qk, wk, fk, ak).as_vector())
        except DynamicsError as exc:
            raise LogError(path, topic, f"at joint sample {k}: {exc}") from exc
    return keep, np.array(rows_out).reshape(-1, 13)
