"""Record or compare a controller trajectory: the step's outputs before and after an optimisation.

    ./blindgrasp exec python tools/controller_golden.py record /tmp/golden.pkl
    ./blindgrasp exec python tools/controller_golden.py compare /tmp/golden.pkl

Both laws run through OFF, HOLD, TRACK (a reference ramp, a tolerance band that gates), POSTURE,
GRAVITY and GRASP with dither on, under every task frame (fingertips, contacts with flickering
synthetic readings, object_pose with delayed synthetic pose samples), and with the optional terms
(null-space posture, object-weight feed-forward, joint damping). Every torque and every field of
StepInfo is recorded; compare prints the largest absolute and relative deviation per field and
fails on a relative deviation above 1e-9 (of the field's scale) or any differing flag or string.
"""

from __future__ import annotations

import math
import pickle
import sys
from dataclasses import fields

import numpy as np

from allegro_description.frame import virtual_frame_pose
from allegro_description.transforms import matrix_quaternion
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import Frame, Mode, StepInfo, make_controller
from blindgrasp_controller.params import config_from, defaults

DT = 0.003


CASES = [
    ("proposed", "fingertips", {}),
    ("proposed", "fingertips", {"null_space_stiffness": 0.2, "null_space_damping": 0.01, "nominal_object_mass": 0.1}),
    ("proposed", "contacts", {}),
    ("proposed", "object_pose", {"pose_dither": True}),
    ("proposed", "object_pose", {"pose_learn_rolling": False}),
    ("conventional", "fingertips", {}),
    ("conventional", "fingertips", {"joint_damping": 0.01, "null_space_stiffness": 0.2}),
    ("conventional", "contacts", {"contact_damping_scale": False}),
]


def _run(kind: str, task_frame: str, extra: dict, seed: int) -> list[tuple]:
    values = defaults()
    values["dither_enabled"] = True
    values["check_reach"] = False
    values["task_frame"] = task_frame
    config = config_from(values).with_(**extra)
    controller = make_controller(kind, config)
    rng = np.random.default_rng(seed)
    out = []
    phase = rng.uniform(0, 2 * np.pi, 16)
    # Mode script: (first step, action)
    script = {
        5: ("mode", Mode.HOLD),
        60: ("ref", (Frame.INITIAL, [0.0, -0.004, 0.006], [0.05, -0.03, 0.15], None, 0.6)),
        61: ("mode", Mode.TRACK),
        300: ("ref", (Frame.CURRENT, [0.001, 0.0, 0.0], [0.0, 0.0, -0.05], [0.0, 0.0, 0.002, 0.0, 0.0, 0.05], 0.3)),
        520: ("mode", Mode.HOLD),
        600: ("mode", Mode.POSTURE, "open"),
        700: ("mode", Mode.GRAVITY),
        760: ("mode", Mode.HOLD),
        780: ("mode", Mode.TRACK),
        781: ("ref", (Frame.ABSOLUTE, None, None, None, 0.4)),
        950: ("mode", Mode.GRASP),
        1100: ("mode", Mode.HOLD),
        1150: ("mode", Mode.OFF),
        1160: ("mode", Mode.HOLD),
        1161: ("mode", Mode.TRACK),
    }
    steps = 1300
    for k in range(steps):
        t = DT * (k + 1) + (0.0005 if k == 400 else 0.0)  # one irregular interval
        q = SPHERE_GRASP + 0.02 * np.sin(2 * np.pi * 0.7 * t + phase) + rng.normal(scale=0.002, size=16)
        qdot = 0.02 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t + phase) + rng.normal(scale=0.05, size=16)
        if task_frame == "contacts" and k % 3 == 0 and k > 2:
            points = rng.normal(scale=0.004, size=(4, 3)) + np.array([0.0, 0.0, 0.006])
            valid = rng.random(4) > (0.1 if k < 700 else 0.6)
            if k < 30:
                valid[:] = True
            controller.offer_contacts(t - 0.002, points, valid)
        if task_frame == "object_pose" and k % 5 == 0 and 0 < k < 1000 and not 400 < k < 500:
            # The object pose: the fingertip frame of a few ms ago, moved and turned by a slow drift.
            tips = controller.model.fingertip_positions(q)[[0, 1, 3]]
            p_a, r_a = virtual_frame_pose(tips)
            turn = 0.1 * math.sin(0.9 * t)
            c, s = math.cos(turn), math.sin(turn)
            rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            controller.offer_object_pose(t - 0.004, p_a + np.array([0.003, 0.0, 0.001]), matrix_quaternion(r_a @ rz))
        action = script.get(k)
        if action is not None:
            if action[0] == "mode":
                ok, message = controller.set_mode(action[1], posture=action[2] if len(action) > 2 else "")
                out.append(("mode", ok, message))
            else:
                frame, translation, rotation, tolerance, duration = action[1]
                if frame == Frame.ABSOLUTE:
                    x = controller._last_x
                    translation, rotation = x[:3] + np.array([0.0, 0.003, 0.0]), x[3:] + np.array([0.0, 0.02, 0.0])
                result = controller.set_reference(frame, translation, rotation, tolerance, duration)
                out.append(("ref", result.accepted, result.message, result.reference_goal, result.tolerance))
        tau, info = controller.step(t, q, qdot)
        out.append(("step", tau.copy(), {f.name: _copy(getattr(info, f.name)) for f in fields(StepInfo)}))
    return out


def _copy(value: object) -> object:
    return value.copy() if isinstance(value, np.ndarray) else value


def record() -> dict:
    return {f"{kind}/{frame}/{i}": _run(kind, frame, extra, i) for i, (kind, frame, extra) in enumerate(CASES)}


def compare(golden: dict, current: dict) -> bool:
    worst: dict[str, tuple[float, float]] = {}
    problems: list[str] = []
    for case, rows in golden.items():
        new = current[case]
        if len(new) != len(rows):
            problems.append(f"{case}: {len(new)} rows, golden {len(rows)}")
            continue
        for k, (a, b) in enumerate(zip(rows, new, strict=True)):
            if a[0] != b[0]:
                problems.append(f"{case} row {k}: kind {b[0]} vs {a[0]}")
                continue
            if a[0] == "step":
                items = [("tau", a[1], b[1])] + [(n, a[2][n], b[2][n]) for n in a[2]]
            else:
                items = [(f"{a[0]}[{i}]", u, v) for i, (u, v) in enumerate(zip(a[1:], b[1:], strict=True))]
            for name, u, v in items:
                if isinstance(u, np.ndarray) and u.dtype.kind == "f":
                    if u.shape != v.shape:
                        problems.append(f"{case} row {k} {name}: shape {v.shape} vs {u.shape}")
                        continue
                    diff = float(np.max(np.abs(u - v))) if u.size else 0.0
                    scale = float(np.max(np.abs(u))) if u.size else 0.0
                    rel = diff / scale if scale > 0 else diff
                    old = worst.get(name, (0.0, 0.0))
                    worst[name] = (max(old[0], diff), max(old[1], rel))
                    if rel > 1e-9 and diff > 1e-15:
                        problems.append(f"{case} row {k} {name}: abs {diff:.3g} rel {rel:.3g}")
                elif isinstance(u, float) and not isinstance(u, bool):
                    diff = abs(u - v)
                    rel = diff / abs(u) if u else diff
                    old = worst.get(name, (0.0, 0.0))
                    worst[name] = (max(old[0], diff), max(old[1], rel))
                    if rel > 1e-9 and diff > 1e-15:
                        problems.append(f"{case} row {k} {name}: {v!r} vs {u!r}")
                else:
                    same = np.array_equal(u, v) if isinstance(u, np.ndarray) else u == v
                    if not same or type(u) is not type(v):
                        problems.append(f"{case} row {k} {name}: {v!r} vs {u!r}")
    steps = sum(1 for rows in golden.values() for r in rows if r[0] == "step")
    print(f"{len(golden)} cases, {steps} steps compared")
    for name, (diff, rel) in sorted(worst.items()):
        print(f"  {name:<22} max abs {diff:.3e}  max rel {rel:.3e}")
    for p in problems[:30]:
        print("MISMATCH", p)
    print(f"{len(problems)} mismatches")
    return not problems


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("record", "compare"):
        print(__doc__)
        return 2
    if argv[0] == "record":
        with open(argv[1], "wb") as fh:
            pickle.dump(record(), fh)
        return 0
    with open(argv[1], "rb") as fh:
        golden = pickle.load(fh)
    return 0 if compare(golden, record()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
