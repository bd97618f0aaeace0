"""Judging a trial: tracking metrics for the virtual frame and the true object pose, torque, contacts.

Pure NumPy (no rclpy). Times in the result are seconds after the reference was commanded (t0).

Errors are taken against the reference *goal* (the set-point r = x(0) + Δr at the end of the ramp),
not the ramped reference: the paper's tolerance statements ("reached at 4.56 s") are about the
set-point. Orientation errors are wrapped to (−π, π].

The object's error uses the frame rigidly attached to the object that coincides with the virtual
frame at t0: it is where the virtual frame would be had the fingertips neither rolled nor slipped,
so it can be compared with the same goal and tolerances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.law.controller import Mode
from blindgrasp_trials.analysis.rotations import (
    euler_xyz_from_matrix,
    matrix_from_euler_xyz,
    matrix_from_quaternion,
    wrap_angle,
)
from blindgrasp_trials.bags.trialdata import FINGER_ORDER, TrialData

FloatArray = NDArray[np.float64]
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
# Joints the manipulation uses (index, middle, thumb); the ring finger is parked by a joint PD.
MANIPULATION_FINGERS = ("index", "middle", "thumb")
STEP_EPS = 1e-9


@dataclass
class MetricsConfig:
    """What the judgement needs besides the signals; None means "take it from the recording"."""

    reference_time: float | None = None  # t0 [s, stack clock]
    goal: tuple[float, ...] | None = None  # reference goal (6,) [m, rad]
    delta: tuple[float, ...] | None = None  # commanded Δr (6,), used with x(t0) when goal is None
    tolerance: tuple[float, ...] | None = None  # per axis (6,) [m, rad]
    torque_limit: float = 0.65  # [N m]
    steady_window: float = 1.0  # [s], the "last 1 s" of the steady-state error
    duration: float | None = None  # judge [t0, t0 + duration]; None: the trial's, else all samples

    def __post_init__(self) -> None:
        for name in ("goal", "delta", "tolerance"):
            value = getattr(self, name)
            if value is not None:
                arr = np.asarray(value, dtype=float)
                if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                    raise ValueError(f"{name} must be 6 finite numbers, got {value!r}")
        if self.tolerance is not None and np.any(np.asarray(self.tolerance) <= 0):
            raise ValueError("tolerances must be positive")
        if not (self.torque_limit > 0 and math.isfinite(self.torque_limit)):
            raise ValueError("torque_limit must be positive")
        if not (self.steady_window > 0 and math.isfinite(self.steady_window)):
            raise ValueError("steady_window must be positive")


def axis_metrics(t: ArrayLike, e: ArrayLike, tolerance: float, delta: float, window: float = 1.0) -> dict[str, Any]:
    """Metrics of one error component e(t) = x − goal against a tolerance band ±tolerance.

    ``delta`` is the commanded change on this axis (sign gives the overshoot direction; zero means
    a regulation axis, which has no overshoot, only a peak deviation).
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.shape != e.shape or t.ndim != 1 or t.size == 0:
        raise ValueError("t and e must be non-empty 1-D arrays of equal length")
    if not (tolerance > 0):
        raise ValueError("tolerance must be positive")
    inside = np.abs(e) <= tolerance
    last = e[t >= t[-1] - window]
    result: dict[str, Any] = {
        "final": float(e[-1]),
        "steady_state": float(np.mean(last)),
        "steady_state_abs_max": float(np.max(np.abs(last))),
        "peak_abs": float(np.max(np.abs(e))),
        "tolerance": float(tolerance),
        "in_tolerance_at_end": bool(inside[-1]),
        "first_in_tolerance": _first_time(t, inside),
        "settling_time": _settling_time(t, inside),
    }
    if abs(delta) > STEP_EPS:
        over = max(0.0, float(np.max(np.sign(delta) * e)))
        result["overshoot"] = over
        result["overshoot_percent"] = 100.0 * over / abs(delta)
    else:
        result["overshoot"] = None
        result["overshoot_percent"] = None
    return result


def _first_time(t: FloatArray, inside: NDArray[np.bool_]) -> float | None:
    idx = np.flatnonzero(inside)
    return float(t[idx[0]]) if idx.size else None


def _settling_time(t: FloatArray, inside: NDArray[np.bool_]) -> float | None:
    """Time from which the signal stays inside the band up to the end; None if it ends outside."""
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(t[0]) if outside.size == 0 else float(t[outside[-1] + 1])


def tracking_metrics(
    t: ArrayLike, error: ArrayLike, tolerance: ArrayLike, delta: ArrayLike, window: float = 1.0
) -> dict[str, Any]:
    """Per-axis metrics of a (N, 6) error plus the joint "all axes in tolerance" times."""
    t = np.asarray(t, dtype=float)
    err = np.asarray(error, dtype=float)
    tol = np.asarray(tolerance, dtype=float)
    dlt = np.asarray(delta, dtype=float)
    if err.ndim != 2 or err.shape != (t.size, 6) or tol.shape != (6,) or dlt.shape != (6,):
        raise ValueError("error must be (N, 6) with N times; tolerance and delta 6 numbers")
    if t.size == 0:
        raise ValueError("no samples after the reference time")
    axes = {name: axis_metrics(t, err[:, i], float(tol[i]), float(dlt[i]), window) for i, name in enumerate(AXES)}
    inside_all = np.all(np.abs(err) <= tol, axis=1)
    return {
        "axes": axes,
        "first_in_tolerance": _first_time(t, inside_all),
        "settling_time": _settling_time(t, inside_all),
        "in_tolerance_at_end": bool(inside_all[-1]),
        "final_error": [float(v) for v in err[-1]],
        "steady_state_error": [axes[a]["steady_state"] for a in AXES],
        "duration": float(t[-1] - t[0]),
        "samples": int(t.size),
    }


def object_frame_error(
    t_obj: ArrayLike,
    position: ArrayLike,
    quaternion: ArrayLike,
    *,
    t0: float,
    x0: ArrayLike,
    goal: ArrayLike,
    base: ArrayLike | None = None,
) -> FloatArray:
    """Error (N, 6) of the object-fixed frame that coincides with the virtual frame x0 at t0.

    The frame's origin is the object point that sat at the grasp centroid at t0; its orientation
    is R_o(t) R_o(t0)ᵀ R_0 R(γ0), expressed in the same XYZ Euler angles as the controller's γ_a
    (of R_0ᵀ R, R_0 = base the controller's attitude_base; None: the palm frame).
    """
    t_obj = np.asarray(t_obj, dtype=float)
    p = np.asarray(position, dtype=float)
    rot = matrix_from_quaternion(quaternion)
    x0 = np.asarray(x0, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if p.shape != (t_obj.size, 3) or rot.shape[0] != t_obj.size or t_obj.size == 0:
        raise ValueError("object position (N, 3) and quaternion (N, 4) must match the N times")
    i0 = int(np.argmin(np.abs(t_obj - t0)))  # the object sample nearest to the instant of x0
    rel = rot @ rot[i0].T  # rotation of the object since t0, palm frame
    origin = p + rel @ (x0[:3] - p[i0])
    r0 = np.eye(3) if base is None else np.asarray(base, dtype=float)
    frame = rel @ r0 @ matrix_from_euler_xyz(x0[3:])
    angles = euler_xyz_from_matrix(r0.T @ frame)
    err = np.empty((t_obj.size, 6))
    err[:, :3] = origin - goal[:3]
    err[:, 3:] = wrap_angle(angles - goal[3:])
    return err


def torque_metrics(
    effort: ArrayLike, limit: float, joints: tuple[int, ...] | None = None, saturated: ArrayLike | None = None
) -> dict[str, Any]:
    """Peak and RMS joint torque and the fraction of cycles with a joint at the limit.

    ``saturated`` (per cycle, from ControllerState.saturated) is used when given; the fraction
    recomputed from the efforts (|τ| within 0.1 % of the limit) is always reported too.
    """
    tau = np.asarray(effort, dtype=float)
    if tau.ndim != 2 or tau.shape[0] == 0:
        raise ValueError("effort must be a non-empty (N, joints) array")
    cols = list(joints) if joints is not None else list(range(tau.shape[1]))
    used = np.abs(tau[:, cols])
    at_limit = np.any(used >= limit * (1.0 - 1e-3), axis=1)
    result = {
        "peak": float(np.max(used)),
        "rms": float(np.sqrt(np.mean(used**2))),
        "peak_per_joint": [float(v) for v in np.max(used, axis=0)],
        "rms_per_joint": [float(v) for v in np.sqrt(np.mean(used**2, axis=0))],
        "joints": cols,
        "limit": float(limit),
        "at_limit_fraction": float(np.mean(at_limit)),
        "saturated_fraction": float(np.mean(at_limit)),
        "samples": int(tau.shape[0]),
    }
    if saturated is not None:
        sat = np.asarray(saturated, dtype=bool)
        if sat.size:
            result["saturated_fraction"] = float(np.mean(sat))
    return result


def _reference_time(data: TrialData, config: MetricsConfig) -> float:
    if config.reference_time is not None:
        return float(config.reference_time)
    meta = data.metadata.get("reference_time")
    if meta is not None:
        return float(meta)
    ctrl = data.controller
    if ctrl is not None and ctrl.t.size:
        # First change of the goal (a SetReference call) or entry into TRACK; else the first sample.
        changed = np.flatnonzero(np.any(np.abs(ctrl.reference_goal - ctrl.reference_goal[0]) > 1e-12, axis=1))
        tracking = np.flatnonzero(ctrl.mode == 2)
        candidates = [ctrl.t[i[0]] for i in (changed, tracking) if i.size]
        return float(min(candidates)) if candidates else float(ctrl.t[0])
    if data.joints is not None and data.joints.t.size:
        return float(data.joints.t[0])
    raise ValueError("the recording has neither controller_state nor joint_states")


def compute_metrics(data: TrialData, config: MetricsConfig | None = None) -> dict[str, Any]:
    """All metrics of one trial as a JSON-ready dict (see the module docstring for conventions)."""
    config = config or MetricsConfig()
    ctrl = data.controller
    if ctrl is None or ctrl.t.size == 0:
        raise ValueError("no virtual-frame series: record controller_state or recompute it from joint_states")
    t0 = _reference_time(data, config)
    duration = config.duration
    if duration is None:
        duration = (data.metadata.get("spec") or {}).get("duration")
    t_end = float("inf") if duration is None else t0 + float(duration) + 1e-9
    data = _window(data, t_end)
    ctrl = data.controller
    assert ctrl is not None
    after = ctrl.t >= t0
    if not np.any(after):
        raise ValueError(f"no controller samples after the reference time t0 = {t0:.3f} s")
    i0 = int(np.flatnonzero(after)[0])
    x0 = ctrl.x[i0]
    if config.goal is not None:
        goal = np.asarray(config.goal, dtype=float)
    elif config.delta is not None:
        goal = x0 + np.asarray(config.delta, dtype=float)
    else:
        goal = ctrl.reference_goal[-1]
    if config.tolerance is not None:
        tol = np.asarray(config.tolerance, dtype=float)
    else:
        tol = ctrl.tolerance[-1]
        if not np.all(tol > 0):
            raise ValueError("the recording carries no positive tolerances: pass them explicitly")
    # The commanded step: goal − x(0), x(0) the frame the controller took when it entered HOLD/TRACK
    # (ControllerState.x_initial). It decides the overshoot direction per axis; the frame's small
    # drift between x(0) and t0 must not count as a commanded motion.
    x_initial = ctrl.x_initial[i0] if np.all(np.isfinite(ctrl.x_initial[i0])) else x0
    delta = goal - x_initial
    delta[3:] = wrap_angle(delta[3:])
    delta[np.abs(delta) < 1e-6] = 0.0

    t = ctrl.t[after] - t0
    err_vf = ctrl.x[after] - goal
    err_vf[:, 3:] = wrap_angle(err_vf[:, 3:])
    result: dict[str, Any] = {
        "reference_time": t0,
        "x_at_reference_time": [float(v) for v in x0],
        "goal": [float(v) for v in goal],
        "delta": [float(v) for v in delta],
        "x_initial": [float(v) for v in x_initial],
        "tolerance": [float(v) for v in tol],
        "virtual_frame": tracking_metrics(t, err_vf, tol, delta, config.steady_window),
    }

    drop_time: float | None = None
    obj = data.object
    if obj is not None and obj.t.size:
        dropped = bool(np.any(obj.dropped))
        if dropped:
            first = int(np.flatnonzero(obj.dropped)[0])
            stamped = obj.drop_time[first]
            drop_time = float(stamped if stamped >= 0 else obj.t[first])
        result["dropped"] = dropped
        result["drop_time"] = drop_time
        result["drop_time_after_reference"] = None if drop_time is None else drop_time - t0
        sel = obj.t >= t0
        if np.any(sel):
            base = None
            if ctrl.attitude_base is not None and np.all(np.isfinite(ctrl.attitude_base[i0])):
                base = matrix_from_quaternion(ctrl.attitude_base[i0])
            err_obj = object_frame_error(
                obj.t, obj.position, obj.quaternion, t0=ctrl.t[i0], x0=x0, goal=goal, base=base
            )[sel]
            t_obj = obj.t[sel] - t0
            if drop_time is not None:
                # After the drop the object pose says nothing about manipulation: judge up to the drop.
                keep = obj.t[sel] <= drop_time
                keep[0] = True
                err_obj, t_obj = err_obj[keep], t_obj[keep]
            result["object"] = tracking_metrics(t_obj, err_obj, tol, delta, config.steady_window)
            if drop_time is not None:
                result["object"]["settling_time"] = None
                result["object"]["in_tolerance_at_end"] = False
            gap = np.abs(err_vf - _interp_rows(t, t_obj, err_obj))
            gap[:, 3:] = np.abs(wrap_angle(gap[:, 3:]))
            valid = t <= t_obj[-1]
            if np.any(valid):  # none when the object stopped reporting before the frame's first sample
                result["virtual_frame_object_gap_max"] = [float(v) for v in np.max(gap[valid], axis=0)]
                result["virtual_frame_object_gap_final"] = [float(v) for v in gap[valid][-1]]
            result["min_contacts"] = int(np.min(obj.contacts[sel]))
    else:
        result["dropped"] = None
        result["drop_time"] = None
        result["object"] = None

    if data.contacts is not None and data.contacts.t.size:
        result["contacts"] = _contact_metrics(data, t0, drop_time)
        if "min_contacts" not in result:
            result["min_contacts"] = result["contacts"]["min_contacts"]
    result.setdefault("min_contacts", None)

    joints = _manipulation_joints()
    if data.commands is not None and data.commands.t.size:
        sel = data.commands.t >= t0
        if np.any(sel):
            sat = ctrl.saturated[after] if ctrl.saturated.size == ctrl.t.size else None
            result["torque"] = torque_metrics(data.commands.effort[sel], config.torque_limit, joints, sat)
            result["torque"]["source"] = "effort_commands"
    elif data.joints is not None and data.joints.effort.size:
        sel = data.joints.t >= t0
        if np.any(sel):
            result["torque"] = torque_metrics(data.joints.effort[sel], config.torque_limit, joints)
            result["torque"]["source"] = "joint_states.effort"
    result.setdefault("torque", None)
    result["grasp_taken"] = grasp_metrics(data)
    result["recording"] = recording_gaps(data)
    result["recording_loss"] = recording_loss(data)
    crash = data.metadata.get("crashed")
    result["cut_short"] = crash if isinstance(crash, dict) else None
    # What the verdict judges: the frame the controller closed its loop on. Under object_pose that is
    # the object itself (measured); otherwise the virtual frame of the fingertips (or contacts).
    judged = "object" if task_frame_of(data) == "object_pose" and result.get("object") else "virtual_frame"
    result["task_frame"] = task_frame_of(data)
    result["judged"] = judged
    result["success"] = bool(
        result[judged]["settling_time"] is not None and not result.get("dropped") and not result["cut_short"]
    )
    result["outcome"] = trial_outcome(result)
    return result


def _forces_at(data: TrialData, t: float) -> dict[str, float] | None:
    """Contact normal forces [N] of index, middle and thumb in the contact_state sample nearest t."""
    c = data.contacts
    if c is None or c.t.size == 0:
        return None
    i = int(np.argmin(np.abs(c.t - t)))
    return {f: float(c.normal_force[i, FINGER_ORDER.index(f)]) for f in MANIPULATION_FINGERS}


def grasp_metrics(data: TrialData) -> dict[str, Any] | None:
    """A grasp taken in the recording (the controller in GRASP): how long it closed and how hard it squeezes.

    grasp_time: from the first GRASP cycle to the first HOLD cycle after it (None: it never held);
    squeeze: the contact normal forces (ground truth, contact_state) at HOLD and at the release of the
    object's fixture (the last held sample), with the controller's own report (its event) when the
    recording has it. None when the controller never was in GRASP.
    """
    ctrl = data.controller
    if ctrl is None or not np.any(ctrl.mode == Mode.GRASP):
        return None
    t_cmd = float(ctrl.t[np.flatnonzero(ctrl.mode == Mode.GRASP)[0]])
    holds = np.flatnonzero((ctrl.t > t_cmd) & (ctrl.mode == Mode.HOLD))
    t_hold = float(ctrl.t[holds[0]]) if holds.size else None
    result: dict[str, Any] = {
        "command_time": t_cmd,
        "hold_time": t_hold,
        "grasp_time": None if t_hold is None else t_hold - t_cmd,
        "event": str(data.metadata.get("grasp_event") or ""),
        "squeeze_at_hold": None if t_hold is None else _forces_at(data, t_hold),
        "release_time": None,
        "release_after_hold": None,
        "squeeze_at_release": None,
    }
    obj = data.object
    if t_hold is not None and obj is not None and obj.t.size:
        free = np.flatnonzero((obj.t >= t_hold) & ~obj.held)
        if free.size:
            t_free = float(obj.t[free[0]])
            result["release_time"] = t_free
            result["release_after_hold"] = t_free - t_hold
            result["squeeze_at_release"] = _forces_at(data, float(obj.t[max(free[0] - 1, 0)]))
    for key in ("squeeze_at_hold", "squeeze_at_release"):
        forces = result[key]
        if forces is not None:
            result[key] = {**forces, "total": float(sum(forces.values()))}
    return result


def task_frame_of(data: TrialData) -> str:
    """The controller's task_frame in this trial (the spec's, else the paper's fingertips)."""
    spec = data.metadata.get("spec") or {}
    params = spec.get("controller_params") or {}
    return str(params.get("task_frame", "fingertips"))


# Outcomes of a trial (metrics["outcome"]); the trial command's exit codes follow them.
OUTCOMES = ("success", "tolerance_not_kept", "dropped", "cut_short")


def trial_outcome(metrics: dict[str, Any]) -> str:
    """One of OUTCOMES: cut short by a crashed process first, then a drop, then the tolerance."""
    if metrics.get("cut_short"):
        return "cut_short"
    if metrics.get("dropped"):
        return "dropped"
    return "success" if metrics.get("success") else "tolerance_not_kept"


def recording_gaps(data: TrialData, period: float = CONTROL_PERIOD) -> dict[str, Any]:
    """Per recorded series: samples and intervals longer than 1.5 control periods (lost samples)."""
    out: dict[str, Any] = {}
    series = {
        "controller_state": data.controller.t if data.controller is not None else None,
        "joint_states": data.joints.t if data.joints is not None else None,
        "effort_commands": data.commands.t if data.commands is not None else None,
        "object_state": data.object.t if data.object is not None else None,
        "contact_state": data.contacts.t if data.contacts is not None else None,
        "clock": data.clock,
    }
    for name, t in series.items():
        if t is None or t.size < 2:
            continue
        dt = np.diff(t)
        gaps = dt > 1.5 * period
        out[name] = {
            "samples": int(t.size),
            "gaps": int(np.sum(gaps)),
            "missing_estimate": int(np.sum(np.round(dt[gaps] / period) - 1)),
        }
    return out


def _tick(data: TrialData, period: float) -> float:
    """The stack's tick [s]: the median stamp step of the simulator's (or driver's) joint states."""
    for t in (data.joints.t if data.joints is not None else None, data.clock):
        if t is not None and t.size > 1:
            dt = np.diff(t)
            dt = dt[dt > 0]
            if dt.size:
                return float(np.median(dt))
    return period


def _missing_ticks(t: FloatArray, tick: float) -> int:
    """Samples missing between consecutive stamps of a series published every tick."""
    if t.size < 2:
        return 0
    steps = np.round(np.diff(t) / tick)
    return int(np.sum(np.maximum(steps - 1, 0)))


def _publishing_step(t: FloatArray, tick: float) -> float:
    """A series' own step: the tick times its median stamp step in ticks, at least one tick.

    The emulated CAN hand publishes the world's topics every third period (truth_every).
    """
    if t.size < 2:
        return tick
    dt = np.diff(t)
    dt = dt[dt > 0]
    return tick * max(1.0, float(np.round(np.median(dt) / tick))) if dt.size else tick


def _unmatched(t: FloatArray, other: FloatArray, within: float) -> int:
    """Stamps of t with no stamp of other within ``within`` [s] (other sorted)."""
    if other.size == 0:
        return int(t.size)
    i = np.clip(np.searchsorted(other, t), 1, other.size - 1) if other.size > 1 else np.zeros(t.size, dtype=int)
    nearest = np.minimum(np.abs(other[i] - t), np.abs(other[np.maximum(i - 1, 0)] - t))
    return int(np.sum(nearest > within))


def recording_loss(data: TrialData, period: float = CONTROL_PERIOD) -> dict[str, Any]:
    """Messages missing in the bag (per topic), and separately the ticks the controller skipped.

    ``lost``: recording loss, relative to what was published. The simulator (or driver) publishes
    joint_states, object_state, contact_state and /clock every tick (the emulated CAN hand the world's
    topics every n ticks, judged by their own step): a stamp gap of n steps is n − 1 lost. The
    controller numbers its states (ControllerState.cycle): a jump of k is k − 1 lost; it
    sends one effort command per cycle: fewer commands (distinct stamps) than cycles are lost ones.
    ``controller_skipped_cycles``: ticks the controller never answered (its cycle number did not
    advance over them), counted once; not a recording loss. None without cycle numbers (then
    controller_state gaps count as lost).
    """
    tick = _tick(data, period)
    lost: dict[str, int] = {}
    for name, t in (
        ("joint_states", data.joints.t if data.joints is not None else None),
        ("object_state", data.object.t if data.object is not None else None),
        ("contact_state", data.contacts.t if data.contacts is not None else None),
        ("clock", data.clock),
    ):
        if t is not None:
            # joint_states and /clock define the tick; the world's topics may come every n ticks.
            step = tick if name in ("joint_states", "clock") else _publishing_step(t, tick)
            lost[name] = _missing_ticks(t, step)
    ctrl = data.controller if data.controller is not None and data.controller.source == "controller_state" else None
    skipped: int | None = None
    cycles: int | None = None
    if ctrl is not None and ctrl.t.size:
        if ctrl.cycle is not None:
            jumps = np.diff(ctrl.cycle.astype(np.int64))
            ticks = np.round(np.diff(ctrl.t) / tick).astype(np.int64)
            lost["controller_state"] = int(np.sum(np.maximum(jumps - 1, 0)))
            skipped = int(np.sum(np.maximum(ticks - jumps, 0)))
            cycles = int(ctrl.cycle[-1] - ctrl.cycle[0] + 1)
        else:
            lost["controller_state"] = _missing_ticks(ctrl.t, tick)
    if data.commands is not None:
        cmd_t = data.commands.t
        if ctrl is not None and ctrl.t.size and cycles is not None:
            # Watchdog zero commands may repeat a stamp: count distinct stamps within the cycles' span.
            span = cmd_t[(cmd_t >= ctrl.t[0] - tick / 2) & (cmd_t <= ctrl.t[-1] + tick / 2)]
            lost["effort_commands"] = max(0, cycles - int(np.unique(np.round(span * 1e6)).size))
        elif ctrl is not None and ctrl.t.size:
            lost["effort_commands"] = _unmatched(ctrl.t, cmd_t, tick / 2)  # controller states without a command
        else:
            lost["effort_commands"] = _missing_ticks(cmd_t, tick)
    return {
        "lost": lost,
        "lost_total": int(sum(lost.values())),
        "controller_skipped_cycles": skipped,
        "controller_cycles": cycles,
        "tick": tick,
    }


def _window(data: TrialData, t_end: float) -> TrialData:
    """The recording up to t_end (the simulator runs a few ticks past the trial's end)."""
    if not math.isfinite(t_end):
        return data

    def cut(series: Any) -> Any:
        if series is None:
            return None
        keep = series.t <= t_end
        count = int(np.count_nonzero(keep))
        prefix = bool(np.all(keep[:count]))  # sorted times: a view of the first rows, no copy
        values = {}
        for name, value in vars(series).items():
            is_row = isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == keep.size
            values[name] = (value[:count] if prefix else value[keep]) if is_row else value
        return type(series)(**values)

    return TrialData(
        controller=cut(data.controller),
        joints=cut(data.joints),
        commands=cut(data.commands),
        object=cut(data.object),
        contacts=cut(data.contacts),
        clock=None if data.clock is None else data.clock[data.clock <= t_end],
        metadata=data.metadata,
        message_counts=data.message_counts,
    )


def _interp_rows(t_new: FloatArray, t: FloatArray, values: FloatArray) -> FloatArray:
    return np.stack([np.interp(t_new, t, values[:, i]) for i in range(values.shape[1])], axis=1)


def _manipulation_joints() -> tuple[int, ...]:
    from allegro_description import FINGER_JOINTS  # noqa: PLC0415 - keeps this module importable alone

    return tuple(j for f in MANIPULATION_FINGERS for j in FINGER_JOINTS[f])


def _contact_metrics(data: TrialData, t0: float, drop_time: float | None) -> dict[str, Any]:
    c = data.contacts
    assert c is not None
    sel = c.t >= t0
    if drop_time is not None:
        sel &= c.t <= drop_time
    if not np.any(sel):
        sel = c.t >= t0
    used = [FINGER_ORDER.index(f) for f in MANIPULATION_FINGERS]
    touching = c.in_contact[sel][:, used]
    count = touching.sum(axis=1)
    lost = np.flatnonzero(count < len(used))
    per_finger: dict[str, Any] = {}
    for k, name in zip(used, MANIPULATION_FINGERS, strict=True):
        force = c.normal_force[sel][:, k]
        slip = c.slip_speed[sel][:, k]
        on = c.in_contact[sel][:, k]
        per_finger[name] = {
            "contact_fraction": float(np.mean(on)),
            "normal_force_mean": float(np.mean(force)),
            "normal_force_max": float(np.max(force)),
            "slip_speed_max": float(np.max(slip[on])) if np.any(on) else None,
            "slip_speed_mean": float(np.mean(slip[on])) if np.any(on) else None,
        }
    return {
        "min_contacts": int(np.min(count)),
        "first_contact_loss": float(c.t[sel][lost[0]] - t0) if lost.size else None,
        "fingers": per_finger,
    }
