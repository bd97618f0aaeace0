"""summary.md and heatmaps of a sweep (from its per-trial result files; no Dask, no ROS)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from blindgrasp_trials.analysis.provenance import commit


def _rate(rows: Sequence[dict[str, Any]], key: str) -> str:
    ran = [r for r in rows if r.get("outcome") != "could_not_run"]
    if not ran:
        return "—"
    k = sum(bool(r.get(key)) for r in ran)
    return f"{100.0 * k / len(ran):.0f} % ({k}/{len(ran)})"


def _commits_text(rows: Sequence[dict[str, Any]]) -> str:
    """The commit(s) the trials ran at (a resumed sweep may span several), else the one writing this."""
    ran = sorted({str(r["commit"]) for r in rows if r.get("commit")})
    if not ran:
        return f"commit {commit()} (the summary's; the trials recorded none)"
    return f"trials run at commit {ran[0]}" if len(ran) == 1 else f"trials run at commits {', '.join(ran)}"


def write_summary(
    out: Path, rows: list[dict[str, Any]], ros: list[dict[str, Any]], config: Any, info: dict[str, Any]
) -> dict[str, Any]:
    """Write <out>/summary.md and <out>/heatmap-*.png; returns {"text": ..., "rates": ...}."""
    from blindgrasp_trials.campaigns.sweep import SUCCESS  # noqa: PLC0415

    laws = list(config.laws)
    by_law = {law: [r for r in rows if r["law"] == law] for law in laws}
    sampled = "grid" if config.grid else f"{config.samples} random samples, seed {config.seed}"
    wall = info.get("wall_seconds_total", 0.0)
    lines = [
        "# Robustness sweep",
        "",
        f"{len(rows)} in-process trials ({sampled}"
        f", each with {' and '.join(laws)}), {config.duration:g} s after the command, ramp {config.ramp:g} s; "
        f"{'the paper’s plain law' if config.paper_law else 'the best-known configuration'}. "
        f"Wall time {wall:.0f} s on {info.get('workers')} Dask workers; {_commits_text(rows)}.",
        "",
        f"Success: {SUCCESS}. *Reachable*: the planned grasp makes the commanded motion to its end "
        "(grasp.motion_margin ≥ 0); the object's own in-tolerance at the end is reported beside.",
        "",
        "| law | trials | not dropped | frame in tol. (success) | object in tol. | success, reachable commands "
        "| could not run |",
        "|---|---|---|---|---|---|---|",
    ]
    rates: dict[str, Any] = {}
    for law, rs in by_law.items():
        reach = [r for r in rs if r.get("reachable")]
        held = [{**r, "held": not r.get("dropped")} for r in rs]
        failed = sum(r.get("outcome") == "could_not_run" for r in rs)
        lines.append(
            f"| {law} | {len(rs)} | {_rate(held, 'held')} | {_rate(rs, 'success')} "
            f"| {_rate(rs, 'object_in_tolerance')} "
            f"| {_rate(reach, 'success')} | {failed} |"
        )
        rates[law] = {
            "held": _rate(held, "held"),
            "success": _rate(rs, "success"),
            "success_reachable": _rate(reach, "success"),
            "held_reachable": _rate([{**r, "held": not r.get("dropped")} for r in reach], "held"),
        }
    lines += ["", "## Success per axis value", ""]
    for axis, values in config.axes.items():
        lines += [f"### {axis}", "", "| value | " + " | ".join(f"{law}: success / not dropped" for law in laws) + " |"]
        lines.append("|---|" + "---|" * len(laws))
        for value in values:
            cells = []
            for law in laws:
                sel = [r for r in by_law[law] if r["point"].get(axis) == value]
                held = [{**r, "held": not r.get("dropped")} for r in sel]
                cells.append(f"{_rate(sel, 'success')} / {_rate(held, 'held')}")
            lines.append(f"| {value} | " + " | ".join(cells) + " |")
        lines.append("")
    errors = sorted({r["error"] for r in rows if r.get("error")})
    if errors:
        lines += ["## Trials that could not run", ""] + [f"- {e}" for e in errors[:20]] + [""]
    lines += ["## In-process vs ROS processes", ""]
    if ros:
        same = 0
        lines += [
            "| trial | law | in-process: dropped / frame in tol. | ROS: dropped / frame in tol. | same outcome |",
            "|---|---|---|---|---|",
        ]
        mine = {r["id"]: r for r in rows}
        for r in ros:
            a = mine.get(r["id"], {})
            agree = a.get("dropped") == r.get("dropped") and a.get("frame_in_tolerance") == r.get("frame_in_tolerance")
            same += agree
            lines.append(
                f"| {r['id']} | {r['law']} | {a.get('dropped')} / {a.get('frame_in_tolerance')} "
                f"| {r.get('dropped')} / {r.get('frame_in_tolerance')}{' — ' + r['error'] if r.get('error') else ''} "
                f"| {'yes' if agree else 'NO'} |"
            )
        lines += ["", f"{same} of {len(ros)} re-run as ROS processes give the same outcome."]
        rates["ros_agreement"] = f"{same}/{len(ros)}"
    else:
        lines.append("No ROS re-runs (--ros-fraction 0).")
    figures = heatmaps(out, rows, config)
    if figures:
        lines += ["", "## Heatmaps (success rate, both laws)", ""] + [f"![{f.stem}]({f.name})" for f in figures]
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    return {"text": text, "rates": rates, "figures": [str(f) for f in figures]}


def heatmaps(out: Path, rows: list[dict[str, Any]], config: Any, max_pairs: int = 6) -> list[Path]:
    """One PNG per pair of axes (the first max_pairs pairs): success rate per cell, one panel per law."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    axes = [a for a, v in config.axes.items() if len(v) > 1]
    figures = []
    for a, b in list(itertools.combinations(axes, 2))[:max_pairs]:
        va, vb = list(config.axes[a]), list(config.axes[b])
        fig, panels = plt.subplots(
            1, len(config.laws), figsize=(4.5 * len(config.laws), 0.5 * len(va) + 2.2), squeeze=False
        )
        for panel, law in zip(panels[0], config.laws, strict=True):
            grid = np.full((len(va), len(vb)), np.nan)
            counts = np.zeros((len(va), len(vb)), dtype=int)
            for r in rows:
                if r["law"] != law or r.get("outcome") == "could_not_run":
                    continue
                i, j = va.index(r["point"].get(a)), vb.index(r["point"].get(b))
                grid[i, j] = (0.0 if np.isnan(grid[i, j]) else grid[i, j]) + bool(r.get("success"))
                counts[i, j] += 1
            rate = np.where(counts > 0, grid / np.maximum(counts, 1), np.nan)
            image = panel.imshow(rate, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
            for i, j in itertools.product(range(len(va)), range(len(vb))):
                if counts[i, j]:
                    panel.text(j, i, f"{rate[i, j]:.0%}\n{counts[i, j]}", ha="center", va="center", fontsize=7)
            panel.set_xticks(range(len(vb)), [str(v) for v in vb], rotation=45, ha="right", fontsize=7)
            panel.set_yticks(range(len(va)), [str(v) for v in va], fontsize=7)
            panel.set_xlabel(b)
            panel.set_ylabel(a)
            panel.set_title(f"{law}: success rate (n per cell)", fontsize=9)
        fig.colorbar(image, ax=panels[0].tolist(), shrink=0.8)
        path = out / f"heatmap-{a}-{b}.png"
        fig.savefig(path, dpi=90, bbox_inches="tight")
        plt.close(fig)
        figures.append(path)
    return figures
