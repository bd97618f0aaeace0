"""Fixtures of the blindgrasp_trials tests: synthetic trial bags written with our writer."""

from collections.abc import Callable, Collection, Mapping
from pathlib import Path

import numpy as np
import pytest

from allegro_description import JOINT_NAMES
from blindgrasp_trials.bags.bagfile import TOPICS, TrialBagWriter, make_typestore, object_state_message

DT = 0.003
SENSOR_TOPICS = ("object_pose", "tactile_contacts")


def _stamp(types: dict, t: float):
    sec = int(np.floor(t))
    return types["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))


def _header(types: dict, t: float):
    return types["std_msgs/msg/Header"](stamp=_stamp(types, t), frame_id="palm")


def write_synthetic_bag(
    path: Path,
    ticks: int = 400,
    *,
    with_truth: bool = True,
    reverse_names: bool = False,
    skipped: Collection[int] = (),
    lost: Mapping[str, Collection[int]] | None = None,
    metadata: Mapping[str, object] | None = None,
    with_sensors: bool = False,
) -> None:
    """``skipped``: ticks the controller does not answer; ``lost``: per topic, ticks whose message is
    published (cycle numbers advance) but missing in the bag; ``metadata``: added to the bag's;
    ``with_sensors``: also object_pose (every 11th tick, stamped 10 ticks before, 1 mm behind the truth
    in x) and tactile_contacts (every tick) as the simulator's sensor models publish them; without,
    the bag has neither topic (as bags from before them)."""
    store = make_typestore()
    T = store.types
    meta = {"scenario": "sphere", "controller": "proposed", "mass": 0.2, "reference_time": 0.3, **(metadata or {})}
    lost = lost or {}
    cycle = 0
    topics = TOPICS if with_truth else {k: v for k, v in TOPICS.items() if k in ("joint_states", "controller_state")}
    if not with_sensors:
        topics = {k: v for k, v in topics.items() if k not in SENSOR_TOPICS}
    with TrialBagWriter(path, meta, topics=topics, typestore=store) as bag:
        names = list(JOINT_NAMES)[::-1] if reverse_names else list(JOINT_NAMES)
        for k in range(ticks):
            t = k * DT
            ns = int(1e9 * (1000.0 + t))
            q = 0.01 * k + np.arange(16, dtype=float)
            order = [JOINT_NAMES.index(n) for n in names]
            js = T["sensor_msgs/msg/JointState"](
                header=_header(T, t), name=names, position=q[order], velocity=np.zeros(16), effort=0.1 * q[order]
            )
            if k not in lost.get("joint_states", ()):
                bag.write_message("joint_states", ns, js)
            answered = k not in skipped
            yaw = 0.0 if t < 0.3 else 0.6 * (1 - np.exp(-(t - 0.3) / 0.2))
            goal = [0.0, 0.0, 0.1, 0.0, 0.0, 0.6 if t >= 0.3 else 0.0]
            cs = T["blindgrasp_msgs/msg/ControllerState"](
                header=_header(T, t),
                controller="proposed",
                task_frame="fingertips",
                task_frame_requested="fingertips",
                mode=2 if t >= 0.3 else 1,
                cycle=cycle,
                posture="",
                torque_rate_limited=False,
                event="",
                x=np.array([0.0, 0.0, 0.1, 0.0, 0.0, yaw]),
                attitude_base=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                x_dot=np.zeros(6),
                x_initial=np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
                reference=np.array(goal),
                reference_goal=np.array(goal),
                error=np.zeros(6),
                error_rate=np.zeros(6),
                manipulation_wrench=np.zeros(6),
                integrator=np.zeros(6),
                tolerance=np.array([0.008] * 3 + [0.06] * 3),
                in_tolerance=np.zeros(6, dtype=bool),
                all_in_tolerance=False,
                integrator_frozen=False,
                dither_active=True,
                saturated=False,
                saturated_joints=0,
                internal_force_gain=80.0,
                loop_period=DT,
                compute_time=1e-4,
            )
            cycle += answered
            if answered and k not in lost.get("controller_state", ()):
                bag.write_message("controller_state", ns, cs)
            if not with_truth:
                continue
            cmd = T["sensor_msgs/msg/JointState"](
                header=_header(T, t), name=list(JOINT_NAMES), position=np.zeros(0), velocity=np.zeros(0), effort=0.1 * q
            )
            if answered and k not in lost.get("effort_commands", ()):
                bag.write_message("effort_commands", ns, cmd)
            quat = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]
            obj = object_state_message(T, _header(T, t), (0.0, 0.0, 0.1), quat, held=t < 0.1)
            bag.write_message("object_state", ns, obj)
            tips = [
                T["blindgrasp_msgs/msg/FingertipContact"](
                    finger=f,
                    in_contact=f != "ring",
                    normal_force=0.0 if f == "ring" else 1.5,
                    slip_speed=0.001,
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                )
                for f in ("index", "middle", "ring", "thumb")
            ]
            bag.write_message(
                "contact_state", ns, T["blindgrasp_msgs/msg/ContactState"](header=_header(T, t), fingertips=tips)
            )
            if with_sensors:
                _write_sensors(bag, T, k, ns)
            sec = int(np.floor(t))
            clock = T["rosgraph_msgs/msg/Clock"](clock=_stamp(T, t))
            assert sec >= 0
            bag.write_message("/clock", ns, clock)
            if k == ticks - 1:
                status = T["diagnostic_msgs/msg/DiagnosticStatus"](
                    level=0, name="blindgrasp_sim", message="running", hardware_id="pybullet",
                    values=[T["diagnostic_msgs/msg/KeyValue"](key="lockstep_timeouts", value="0")],
                )  # fmt: skip
                diag = T["diagnostic_msgs/msg/DiagnosticArray"](header=_header(T, t), status=[status])
                bag.write_message("/diagnostics", ns, diag)


def _yaw(t: float) -> float:
    return 0.0 if t < 0.3 else 0.6 * (1 - np.exp(-(t - 0.3) / 0.2))


def _write_sensors(bag: TrialBagWriter, T: dict, k: int, ns: int) -> None:
    if k % 11 == 10:  # measured 10 ticks (30 ms) ago, published now
        m = (k - 10) * DT
        yaw = _yaw(m)
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=-0.001, y=0.0, z=0.1),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)),
        )
        header = T["std_msgs/msg/Header"](stamp=_stamp(T, m), frame_id="palm_link")
        bag.write_message("object_pose", ns, T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose))
    contacts = [
        T["blindgrasp_msgs/msg/TactileContact"](
            finger=f,
            valid=f != "ring",
            point=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0 if f == "ring" else 0.012),
            normal_force=1.5 if f != "ring" else 0.0,
        )
        for f in ("thumb", "ring", "index", "middle")  # any order
    ]
    header = T["std_msgs/msg/Header"](stamp=_stamp(T, k * DT), frame_id="")
    tactile = T["blindgrasp_msgs/msg/TactileContacts"](header=header, contacts=contacts)
    bag.write_message("tactile_contacts", ns, tactile)


@pytest.fixture
def synthetic_bag() -> Callable[..., None]:
    """``synthetic_bag(path, ticks=400, with_truth=True, reverse_names=False, skipped=(), lost=None, metadata=None)``.

    A 0.6 rad yaw trial (see write_synthetic_bag).
    """
    return write_synthetic_bag
