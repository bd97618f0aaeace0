"""Figures of trials (matplotlib, Agg backend): errors with tolerance bands, torques, contact forces.

Every function writes one PNG and returns its path; nothing here imports rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl

mpl.use("Agg")  # headless; must precede pyplot
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from blindgrasp_trials.analysis.metrics import AXES, object_frame_error
from blindgrasp_trials.analysis.rotations import wrap_angle
from blindgrasp_trials.bags.trialdata import FINGER_ORDER, TrialData

FloatArray = NDArray[np.float64]
COLOURS = ("tab:blue", "tab:orange", "tab:green")
POSITION_SCALE = 1000.0  # plot positions in mm
DPI = 110


def error_series(data: TrialData, metrics: dict[str, Any]) -> dict[str, tuple[FloatArray, FloatArray] | None]:
    """(t, e) after t0 for the virtual frame and, when recorded, the object-fixed frame."""
    ctrl = data.controller
    assert ctrl is not None
    t0 = metrics["reference_time"]
    goal = np.asarray(metrics["goal"])
    sel = ctrl.t >= t0
    e = ctrl.x[sel] - goal
    e[:, 3:] = wrap_angle(e[:, 3:])
    out: dict[str, tuple[FloatArray, FloatArray] | None] = {"virtual_frame": (ctrl.t[sel] - t0, e), "object": None}
    obj = data.object
    if obj is not None and obj.t.size and np.any(obj.t >= t0):
        i0 = int(np.flatnonzero(sel)[0])
        x0 = np.asarray(metrics["x_at_reference_time"])
        eo = object_frame_error(obj.t, obj.position, obj.quaternion, t0=float(ctrl.t[i0]), x0=x0, goal=goal)
        keep = obj.t >= t0
        drop = metrics.get("drop_time")
        if drop is not None:
            keep &= obj.t <= drop
        if np.any(keep):
            out["object"] = (obj.t[keep] - t0, eo[keep])
    return out


def _band(ax: Any, tol: float, scale: float) -> None:
    ax.axhspan(-tol * scale, tol * scale, color="0.85", zorder=0, lw=0)
    ax.axhline(0.0, color="0.5", lw=0.6, zorder=1)


def plot_errors(data: TrialData, metrics: dict[str, Any], path: Path, title: str = "") -> Path:
    """Position [mm] and orientation [rad] error per axis; grey band = tolerance; dashed = object."""
    series = error_series(data, metrics)
    tol = metrics["tolerance"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for row, (ax, cols, scale, unit) in enumerate(
        ((axes[0], (0, 1, 2), POSITION_SCALE, "mm"), (axes[1], (3, 4, 5), 1.0, "rad"))
    ):
        # One band per row: the axes share a tolerance in the paper's set-ups; draw the widest.
        _band(ax, max(tol[c] for c in cols), scale)
        for k, c in enumerate(cols):
            vf = series["virtual_frame"]
            assert vf is not None
            ax.plot(vf[0], vf[1][:, c] * scale, color=COLOURS[k], lw=1.2, label=f"e{c + 1} ({AXES[c]}) frame")
            obj = series["object"]
            if obj is not None:
                ax.plot(obj[0], obj[1][:, c] * scale, color=COLOURS[k], lw=1.0, ls="--", label=f"e{c + 1} object")
        ax.set_ylabel(f"{'position' if row == 0 else 'orientation'} error [{unit}]")
        ax.legend(loc="upper right", fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
    _mark_events(axes, metrics)
    axes[1].set_xlabel("time after the reference command [s]")
    fig.suptitle(title or "tracking error (solid: virtual frame, dashed: object; grey: tolerance)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _mark_events(axes: Sequence[Any], metrics: dict[str, Any]) -> None:
    settle = metrics["virtual_frame"].get("settling_time")
    drop = metrics.get("drop_time_after_reference")
    for ax in axes:
        if settle is not None:
            ax.axvline(settle, color="tab:green", lw=0.8, ls=":")
        if drop is not None:
            ax.axvline(drop, color="tab:red", lw=1.0, ls="-.")
    if settle is not None:
        axes[0].annotate(f"settled {settle:.2f} s", (settle, 0.98), xycoords=("data", "axes fraction"), fontsize=7)
    if drop is not None:
        axes[0].annotate(f"dropped {drop:.2f} s", (drop, 0.9), xycoords=("data", "axes fraction"), fontsize=7)


def plot_torques(data: TrialData, metrics: dict[str, Any], path: Path) -> Path:
    """Commanded joint torques per finger with the ±limit lines."""
    src = data.commands if data.commands is not None and data.commands.t.size else data.joints
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    limit = metrics["torque"]["limit"] if metrics.get("torque") else 0.65
    t0 = metrics["reference_time"]
    if src is not None:
        for f, (ax, finger) in enumerate(zip(axes, FINGER_ORDER, strict=True)):
            for j in range(4):
                ax.plot(src.t - t0, src.effort[:, 4 * f + j], lw=0.7, label=f"joint {4 * f + j}")
            ax.axhline(limit, color="tab:red", lw=0.6, ls="--")
            ax.axhline(-limit, color="tab:red", lw=0.6, ls="--")
            ax.set_ylabel(f"{finger} [N m]")
            ax.legend(loc="upper right", fontsize=7, ncol=4)
            ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time after the reference command [s]")
    fig.suptitle("joint torque commands (red: actuator limit)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_contacts(data: TrialData, metrics: dict[str, Any], path: Path) -> Path | None:
    """Fingertip normal forces (top) and slip speeds (bottom); None when no contact state was recorded."""
    c = data.contacts
    if c is None or c.t.size == 0:
        return None
    t = c.t - metrics["reference_time"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for k, finger in enumerate(FINGER_ORDER):
        if finger == "ring":
            continue
        axes[0].plot(t, c.normal_force[:, k], lw=0.8, label=finger)
        axes[1].plot(t, 1000.0 * c.slip_speed[:, k], lw=0.8, label=finger)
    axes[0].set_ylabel("normal force [N]")
    axes[1].set_ylabel("slip speed [mm/s]")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=7)
        ax.grid(alpha=0.3)
    _mark_events(axes, metrics)
    axes[1].set_xlabel("time after the reference command [s]")
    fig.suptitle("fingertip contacts (simulator ground truth)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_trial(data: TrialData, metrics: dict[str, Any], out_dir: Path, title: str = "") -> list[Path]:
    """All per-trial figures into out_dir: errors.png, torques.png, contacts.png (when recorded)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        plot_errors(data, metrics, out_dir / "errors.png", title),
        plot_torques(data, metrics, out_dir / "torques.png"),
    ]
    contacts = plot_contacts(data, metrics, out_dir / "contacts.png")
    if contacts is not None:
        paths.append(contacts)
    return paths


def plot_comparison(
    runs: Sequence[tuple[str, TrialData, dict[str, Any]]],
    path: Path,
    *,
    components: Sequence[int] = (0, 1, 2, 3, 4, 5),
    rows: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """The paper-style comparison: one row per group of runs, position and orientation error columns.

    ``runs`` are (label, data, metrics). With ``rows`` given, a run goes to the first row whose
    name is a prefix of its label (e.g. row "0.20 kg" collects "0.20 kg proposed" and
    "0.20 kg conventional"); without, every run gets its own row. If ``components`` is a single
    index, all runs are overlaid in one panel (the paper's ε figure shows e5 only).
    """
    if len(components) == 1:
        return _plot_single_component(runs, path, components[0], title)
    row_names = list(rows) if rows else [label for label, _, _ in runs]
    fig, axes = plt.subplots(len(row_names), 2, figsize=(11, 2.6 * len(row_names) + 0.6), squeeze=False)
    styles = ("-", "--", ":", "-.")
    for r, row in enumerate(row_names):
        members = [run for run in runs if run[0].startswith(row)] if rows else [runs[r]]
        for s, (label, data, metrics) in enumerate(members):
            series = error_series(data, metrics)["virtual_frame"]
            assert series is not None
            t, e = series
            suffix = label[len(row) :].strip() if rows else ""
            for col, cols, scale in ((0, (0, 1, 2), POSITION_SCALE), (1, (3, 4, 5), 1.0)):
                ax = axes[r, col]
                if s == 0:
                    _band(ax, max(metrics["tolerance"][c] for c in cols), scale)
                for k, c in enumerate(cols):
                    if c not in components:
                        continue
                    name = f"e{c + 1}" + (f" {suffix}" if suffix else "")
                    ax.plot(t, e[:, c] * scale, color=COLOURS[k], ls=styles[s % 4], lw=1.1, label=name)
                drop = metrics.get("drop_time_after_reference")
                if drop is not None:
                    ax.axvline(drop, color="tab:red", lw=1.0, ls=styles[s % 4])
        axes[r, 0].set_ylabel(f"{row}\nposition [mm]", fontsize=8)
        axes[r, 1].set_ylabel("orientation [rad]", fontsize=8)
        for ax in axes[r]:
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=6, ncol=2)
    for ax in axes[-1]:
        ax.set_xlabel("time after the reference command [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _plot_single_component(
    runs: Sequence[tuple[str, TrialData, dict[str, Any]]], path: Path, component: int, title: str
) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    scale = POSITION_SCALE if component < 3 else 1.0
    if runs:
        _band(ax, max(m["tolerance"][component] for _, _, m in runs), scale)
    for label, data, metrics in runs:
        series = error_series(data, metrics)["virtual_frame"]
        assert series is not None
        (line,) = ax.plot(series[0], series[1][:, component] * scale, lw=1.2, label=label)
        drop = metrics.get("drop_time_after_reference")
        if drop is not None:
            ax.axvline(drop, color=line.get_color(), lw=1.0, ls="-.")
    ax.set_xlabel("time after the reference command [s]")
    ax.set_ylabel(f"e{component + 1} ({AXES[component]}) [{'mm' if component < 3 else 'rad'}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
