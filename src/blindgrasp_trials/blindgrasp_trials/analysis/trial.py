"""From a recorded bag to metrics.json, figures and text: shared by `trial` and `report` (no rclpy).

A bag recorded on hardware with ``ros2 bag record`` may lack controller_state; the virtual frame
is then recomputed from joint_states with the controller's own kinematics
(``blindgrasp_controller.law.virtual_frame_of_joints``: its HandModel, its fingers, allegro_description.frame).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from blindgrasp_trials.analysis.metrics import AXES, MetricsConfig, compute_metrics
from blindgrasp_trials.analysis.plots import plot_trial
from blindgrasp_trials.bags.bagfile import read_trial
from blindgrasp_trials.bags.trialdata import ControllerSeries, JointSeries, TrialData
from blindgrasp_trials.campaigns.suites import DEFAULT_TOLERANCE


def virtual_frame_from_joints(
    joints: JointSeries, delta: Sequence[float], tolerance: Sequence[float]
) -> ControllerSeries:
    """The virtual frame x(t) from joint angles, as the controller computes it (its kinematic model, its fingers).

    The goal is x(first sample) + delta (the recording carries no reference).
    """
    from blindgrasp_controller.hand_model import HandModel  # noqa: PLC0415 - only for bags without controller_state
    from blindgrasp_controller.law import virtual_frame_of_joints  # noqa: PLC0415

    model = HandModel()
    good = np.all(np.isfinite(joints.position), axis=1)
    if not np.any(good):
        raise ValueError("joint_states carry no complete joint positions: cannot recompute the virtual frame")
    t = joints.t[good]
    x = np.array([virtual_frame_of_joints(q, model) for q in joints.position[good]])
    n = t.size
    goal = np.tile(x[0] + np.asarray(delta, dtype=float), (n, 1))
    return ControllerSeries(
        t=t,
        x=x,
        reference=goal,
        reference_goal=goal,
        tolerance=np.tile(np.asarray(tolerance, dtype=float), (n, 1)),
        saturated=np.zeros(0, dtype=bool),
        mode=np.full(n, 2, dtype=np.uint8),
        x_initial=np.tile(x[0], (n, 1)),
        source="joint_states",
    )


def analyse_bag(
    bag: Path,
    out_dir: Path | None = None,
    *,
    delta: Sequence[float] | None = None,
    tolerance: Sequence[float] | None = None,
    reference_time: float | None = None,
    torque_limit: float = 0.65,
    plots: bool = True,
) -> tuple[dict[str, Any], TrialData]:
    """Read a bag, compute the metrics, write metrics.json and the figures into out_dir."""
    data = read_trial(bag)
    spec = data.metadata.get("spec") or {}
    if delta is None and data.controller is None:
        delta = spec.get("reference", (0.0,) * 6)
    if tolerance is None and data.controller is None:
        tolerance = spec.get("tolerance", DEFAULT_TOLERANCE)
    recomputed = False
    if data.controller is None:
        if data.joints is None:
            raise ValueError(f"{bag}: neither controller_state nor joint_states recorded")
        assert delta is not None
        assert tolerance is not None
        data.controller = virtual_frame_from_joints(data.joints, delta, tolerance)
        recomputed = True
    config = MetricsConfig(
        reference_time=reference_time,
        delta=tuple(delta) if delta is not None and not recomputed else None,
        tolerance=tuple(tolerance) if tolerance is not None else None,
        torque_limit=torque_limit,
    )
    metrics = compute_metrics(data, config)
    metrics["virtual_frame_source"] = "joint_states (recomputed)" if recomputed else "controller_state"
    metrics["trial"] = spec or None
    metrics["metadata"] = {k: v for k, v in data.metadata.items() if k != "spec"}
    metrics["message_counts"] = data.message_counts
    metrics["diagnostics"] = data.diagnostics
    metrics["bag"] = str(bag)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2) + "\n")
        if plots:
            title = spec.get("label") or spec.get("name") or bag.parent.name
            metrics["figures"] = [str(p) for p in plot_trial(data, metrics, out_dir, str(title))]
            (out_dir / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2) + "\n")
    return metrics, data


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _fmt(value: float | None, scale: float = 1.0, width: int = 8, prec: int = 2) -> str:
    return f"{'—':>{width}}" if value is None else f"{value * scale:>{width}.{prec}f}"


def _row(label: str, values: Sequence[float | None]) -> str:
    cells = [_fmt(v, 1000.0 if i < 3 else 1.0, 10, 2 if i < 3 else 3) for i, v in enumerate(values)]
    return f"  {label:<28}" + "".join(cells)


def _squeeze(forces: dict[str, float] | None) -> str:
    if not forces:
        return "-"
    return ", ".join(f"{forces[f]:.2f}" for f in ("index", "middle", "thumb")) + f" N (sum {forces['total']:.2f} N)"


def _grasp_lines(grasp: dict[str, Any]) -> list[str]:
    """The take-grasp part of the summary: grasp time and squeeze."""
    if grasp.get("grasp_time") is None:
        return [f"  grasp: GRASP at {grasp['command_time']:.3f} s never reached HOLD"]
    lines = [
        f"  grasp: GRASP -> HOLD in {grasp['grasp_time']:.2f} s (at {grasp['hold_time']:.3f} s); squeeze at HOLD "
        f"(contact normal force index, middle, thumb) {_squeeze(grasp['squeeze_at_hold'])}"
    ]
    if grasp.get("release_after_hold") is not None:
        lines.append(
            f"  fixture let go {grasp['release_after_hold']:.2f} s after HOLD; squeeze then "
            f"{_squeeze(grasp['squeeze_at_release'])}"
        )
    if grasp.get("event"):
        lines.append(f"  controller: {grasp['event']}")
    return lines


def summary_text(metrics: dict[str, Any]) -> str:
    """The one-screen summary printed after a trial or a report."""
    spec = metrics.get("trial") or {}
    lines = []
    if spec:
        mass = spec.get("mass")
        true_mass = "scenario default" if mass is None else f"{mass:.2f} kg"
        gains = str(spec.get("gain_profile"))
        if spec.get("epsilon") is not None:
            gains += f" ε = {spec['epsilon']}"
        overrides = {**(spec.get("controller_params") or {}), **(spec.get("sim_params") or {})}
        dither = overrides.get("dither_enabled", spec.get("dither"))
        lines.append(
            f"trial {spec.get('name')}: {spec.get('scenario')}, {spec.get('controller')} controller, "
            f"m_o = {true_mass}, m̂_o = {spec.get('mass_estimate', 0):.2f} kg, {gains}"
            f"{', dither' if dither else ', no dither'}"
        )
        if overrides:
            lines.append("  parameters set for this trial: " + ", ".join(f"{k} = {v}" for k, v in overrides.items()))
        lines.append("  " + additions_text(spec))
    lines.append(
        "Δr = (" + ", ".join(f"{v:.3g}" for v in metrics["delta"]) + ")   tolerance = ("
        + ", ".join(f"{v:.3g}" for v in metrics["tolerance"]) + f")   t0 = {metrics['reference_time']:.3f} s"
    )  # fmt: skip
    lines.append(f"  {'error':<28}" + "".join(f"{a + (' mm' if i < 3 else ' rad'):>10}" for i, a in enumerate(AXES)))
    judged = [("virtual frame", metrics["virtual_frame"])]
    if metrics.get("object"):
        judged.append(("object", metrics["object"]))
    for name, m in judged:
        lines.append(_row(f"{name} final", m["final_error"]))
        lines.append(_row(f"{name} mean last 1 s", m["steady_state_error"]))
        lines.append(_row(f"{name} peak |e|", [m["axes"][a]["peak_abs"] for a in AXES]))
        lines.append(_row(f"{name} overshoot", [m["axes"][a]["overshoot"] for a in AXES]))
    for name, m in judged:
        lines.append(
            f"  {name}: tolerance first reached {_fmt(m['first_in_tolerance'], width=0)} s, "
            f"settled (kept) from {_fmt(m['settling_time'], width=0)} s, in tolerance at the end: "
            f"{'yes' if m['in_tolerance_at_end'] else 'no'}"
        )
    if metrics.get("dropped") is None:
        lines.append("  object: no ground truth in this recording")
    else:
        drop = metrics.get("drop_time_after_reference")
        lines.append(
            f"  dropped: {f'YES at {drop:.2f} s' if metrics['dropped'] else 'no'}   "
            f"min contacts: {metrics.get('min_contacts')}"
        )
    taken = metrics.get("grasp_taken")
    if taken:
        lines.extend(_grasp_lines(taken))
    tq = metrics.get("torque")
    if tq:
        lines.append(
            f"  torque ({tq['source']}): peak {tq['peak']:.3f} N m, RMS {tq['rms']:.3f} N m, "
            f"saturated {100 * tq['saturated_fraction']:.1f} % of cycles (limit {tq['limit']} N m)"
        )
    if metrics.get("virtual_frame_object_gap_max"):
        gap = metrics["virtual_frame_object_gap_max"]
        lines.append(
            f"  frame-object gap max: {1000 * max(gap[:3]):.1f} mm, {max(gap[3:]):.3f} rad"
            "  (the tips roll: the virtual frame is not the object)"
        )
    rec = metrics.get("recording") or {}
    if rec:
        lines.append(
            f"  recorded: {rec.get('joint_states', {}).get('samples', 0)} joint states, "
            f"{rec.get('controller_state', {}).get('samples', 0)} controller states; "
            + _loss_text(metrics.get("recording_loss"))
        )
    sim_diag = (metrics.get("diagnostics") or {}).get("blindgrasp_sim")
    rtf = (metrics.get("metadata") or {}).get("real_time_factor")
    if sim_diag:
        lines.append(
            f"  simulator: {sim_diag.get('mode')}, lockstep timeouts {sim_diag.get('lockstep_timeouts')}, "
            f"commands rejected {sim_diag.get('commands_rejected')}"
            + (f", real-time factor {rtf:.2f} while manipulating" if isinstance(rtf, float) else "")
        )
    lines.append(f"  verdict: {_verdict(metrics)}")
    return "\n".join(lines)


def additions_text(spec: dict[str, Any]) -> str:
    """What the trial adds to the paper's law (ours) and what it assumes of the simulated hand."""
    ctrl = spec.get("controller_params") or {}
    sim = spec.get("sim_params") or {}
    ours = []
    if float(ctrl.get("null_space_stiffness", 0.0) or 0.0) > 0.0:
        ours.append(
            f"null-space posture K_n {ctrl['null_space_stiffness']} N·m/rad, D_n {ctrl.get('null_space_damping', 0)}"
        )
    for scale in ("kp_scale", "ki_scale", "kd_scale"):
        if ctrl.get(scale) is not None:
            ours.append(f"{scale} {ctrl[scale]}")
    if float(ctrl.get("gating_fraction", 1.0)) < 1.0:
        ours.append(f"the gate closes at {ctrl['gating_fraction']} of the band")
    if any(float(v) > 0.0 for v in ctrl.get("crossing_reset") or ()):
        ours.append(f"the integral dropped at the first zero crossing (crossing_reset {ctrl['crossing_reset']})")
    if float(ctrl.get("squeeze_friction", 0.0) or 0.0) > 0.0:
        ours.append(f"the squeeze grown to keep each tip's force in a friction cone of μ̂ {ctrl['squeeze_friction']}")
    if ctrl.get("attitude_frame", "palm") == "grasp":
        ours.append("γ_a measured from the grasp's frame (attitude_frame grasp)")
    measures = []
    if ctrl.get("dither_enabled", spec.get("dither")):
        measures.append("dither")
    if float(spec.get("mass_estimate") or 0.0) > 0.0:
        measures.append(f"weight feed-forward m̂_o {spec['mass_estimate']:.2f} kg")
    if ctrl.get("tolerance_gating", True) is not False:
        measures.append("tolerance gating")
    hand = [
        f"object μ {spec['friction']}" if spec.get("friction") is not None else "the scenario's object friction",
        f"static joint friction {sim.get('coulomb_friction', 0.0)} N·m",
        f"armature {sim.get('joint_armature', [0.01])} kg·m²",
    ]
    return (
        f"added to the paper's law (ours): {', '.join(ours) or 'nothing'}; the paper's hardware measures: "
        f"{', '.join(measures) or 'none'}; simulated hand: {', '.join(hand)}"
    )


def _loss_text(loss: dict[str, Any] | None) -> str:
    """Recording loss and the controller's skipped cycles, each counted once and named."""
    if not loss:
        return "recording loss not computed"
    lost = {k: v for k, v in loss["lost"].items() if v}
    text = f"lost in the recording: {loss['lost_total']} messages"
    if lost:
        text += " (" + ", ".join(f"{k} {v}" for k, v in lost.items()) + ")"
    skipped = loss.get("controller_skipped_cycles")
    if skipped is None:
        return text + "; controller cycles skipped: unknown (no cycle numbers)"
    return text + f"; the controller skipped {skipped} ticks (not answered by it, not a recording loss)"


def crash_text(crash: dict[str, Any]) -> str:
    """'controller was killed by SIGSEGV (exit code -11) at 2.31 s', from metrics['cut_short']."""
    when = crash.get("time_after_reference")
    at = f" at {when:.2f} s" if isinstance(when, int | float) else ""
    return f"{crash.get('process')} {crash.get('description')}{at}"


def _verdict(metrics: dict[str, Any]) -> str:
    crash = metrics.get("cut_short")
    if crash:
        return f"CUT SHORT by a crashed process: {crash_text(crash)}; the metrics cover the recording up to then"
    judged = "the object" if metrics.get("judged") == "object" else "the virtual frame"
    kept = "reached and kept the tolerance" if metrics["success"] else "NOT reached/kept"
    return f"{kept} (judged: {judged}; task frame {metrics.get('task_frame', 'fingertips')})"


def markdown_table(rows: Sequence[tuple[str, dict[str, Any] | None, str]], papers: Sequence[str] = ()) -> str:
    """Suite summary: one row per trial (label, metrics or None when it failed, trial directory).

    ``papers``: per row, what the paper reports for that case (empty when not given).
    """
    head = (
        "| trial | paper | dropped (s) | first in tol. (s) | settled (s) | final e [mm, mm, mm, rad, rad, rad] "
        "| mean e last 1 s | object final e | peak τ (N m) | sat. % | min contacts |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    out = [head]
    for k, (name, m, where) in enumerate(rows):
        paper = papers[k] if k < len(papers) else ""
        if m is None:
            out.append(f"| {name} | {paper} | run failed: see {where} |  |  |  |  |  |  |  |  |\n")
            continue
        vf = m["virtual_frame"]
        label = f"{name} (CUT SHORT: {crash_text(m['cut_short'])})" if m.get("cut_short") else name

        def vec(v: Sequence[float]) -> str:
            return ", ".join(f"{x * 1000:.1f}" for x in v[:3]) + "; " + ", ".join(f"{x:.3f}" for x in v[3:])

        drop = m.get("drop_time_after_reference")
        dropped = "—" if m.get("dropped") is None else (f"yes, {drop:.2f}" if m["dropped"] else "no")
        obj = vec(m["object"]["final_error"]) if m.get("object") else "—"
        tq = m.get("torque") or {}
        out.append(
            f"| {label} | {paper} | {dropped} | {_fmt(vf['first_in_tolerance'], width=0)} "
            f"| {_fmt(vf['settling_time'], width=0)} "
            f"| {vec(vf['final_error'])} | {vec(vf['steady_state_error'])} | {obj} "
            f"| {tq.get('peak', float('nan')):.3f} | {100 * tq.get('saturated_fraction', float('nan')):.1f} "
            f"| {m.get('min_contacts')} |\n"
        )
    return "".join(out)
