"""Reports over recorded trials: one bag, many bags, or a whole suite directory (no rclpy)."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReaderError

from blindgrasp_trials.analysis.plots import plot_comparison
from blindgrasp_trials.analysis.provenance import generated_by, suite_command
from blindgrasp_trials.analysis.trial import analyse_bag, markdown_table, summary_text
from blindgrasp_trials.campaigns.suites import SUITES, Suite, TrialSpec, get_suite


def find_bags(path: Path) -> list[Path]:
    """Bag directories at or below path (a bag is a directory with metadata.yaml)."""
    if (path / "metadata.yaml").is_file():
        return [path]
    return sorted(p.parent for p in path.rglob("metadata.yaml"))


def _out_for(bag: Path, out: Path | None, many: bool) -> Path:
    # Our trials keep the bag in <trial>/bag: results go next to it, in <trial>/.
    base = bag.parent if bag.name == "bag" else bag
    if out is None:
        return base if bag.name == "bag" else base.parent / f"{base.name}-report"
    return out / base.name if many else out


def report_dirs(
    dirs: Sequence[Path],
    *,
    delta: Sequence[float] | None = None,
    tolerance: Sequence[float] | None = None,
    reference_time: float | None = None,
    torque_limit: float = 0.65,
    out: Path | None = None,
    compare: Path | None = None,
    component: int | None = None,
) -> int:
    """Recompute metrics.json and figures for every bag found; print each summary; exit code.

    With ``compare``, also one comparison figure (all runs overlaid, or only ``component``) and a
    markdown table of all runs, written next to the figure as <name>.md.
    """
    bags = [b for d in dirs for b in find_bags(d)]
    missing = [d for d in dirs if not d.exists()]
    if missing:
        print(f"report: no such directory: {', '.join(map(str, missing))}", file=sys.stderr)
        return 2
    if not bags:
        print("report: no rosbag2 bag (metadata.yaml) found", file=sys.stderr)
        return 2
    failures = 0
    runs = []
    for bag in bags:
        target = _out_for(bag, out, len(bags) > 1)
        try:
            metrics, data = analyse_bag(
                bag, target, delta=delta, tolerance=tolerance, reference_time=reference_time, torque_limit=torque_limit
            )
        except (ValueError, OSError) as exc:
            print(f"{bag}: {exc}", file=sys.stderr)
            failures += 1
            continue
        except AnyReaderError as exc:  # e.g. an .mcap cut off by a crash mid-write: no footer, no summary
            print(f"{bag}: unreadable bag ({exc}); was the recording cut off mid-write?", file=sys.stderr)
            failures += 1
            continue
        print(f"== {bag}\n{summary_text(metrics)}\n  written: {target}/metrics.json and figures\n")
        spec = metrics.get("trial") or {}
        runs.append((str(spec.get("label") or spec.get("name") or target.name), data, metrics))
    if compare is not None and runs:
        components = (0, 1, 2, 3, 4, 5) if component is None else (component,)
        plot_comparison(runs, compare, components=components, title="virtual-frame error (grey: tolerance)")
        table = markdown_table([(label, m, "") for label, _, m in runs])
        compare.with_suffix(".md").write_text(table)
        print(table + f"\n(written {compare} and {compare.with_suffix('.md')})")
    for d in dirs:
        suite = _suite_of(d)
        if suite is not None:
            print(write_suite_report(suite, d, [t.name for t in suite.trials if (d / t.name).is_dir()]))
    return 1 if failures else 0


def _suite_of(path: Path) -> Suite | None:
    """The suite a directory holds: its suite.json (written by `suite`), else a name like <time>-<suite>."""
    marker = path / "suite.json"
    if marker.is_file():
        try:
            return get_suite(json.loads(marker.read_text())["suite"])
        except (ValueError, KeyError, TypeError):
            return None
    for name in SUITES:
        if path.is_dir() and path.name.endswith(name):
            return get_suite(name)
    return None


def _variant(spec: TrialSpec, metrics: dict[str, Any]) -> str:
    """Parameters a recorded trial ran with beyond its suite definition, as text ("" if none)."""
    recorded = metrics.get("trial") or {}
    changes = []
    for key in ("controller_params", "sim_params"):
        ran = recorded.get(key) or {}
        defined = getattr(spec, key)
        changes += [f"{k} = {v}" for k, v in sorted(ran.items()) if defined.get(k) != v]
    return ", ".join(changes)


def write_suite_report(suite: Suite, out: Path, names: Sequence[str]) -> str:
    """summary.md (markdown table) and comparison.png from the trial directories of a suite run."""
    by_name = {t.name: t for t in suite.trials}  # labels; the trial's own spec is in its bag
    rows: list[tuple[str, dict[str, Any] | None, str]] = []
    runs = []
    for name in names:
        spec = by_name[name]
        trial_dir = out / name
        bag = trial_dir / "bag"
        label = spec.label or name
        if not (bag / "metadata.yaml").is_file():
            rows.append((label, None, str(trial_dir)))
            continue
        try:
            metrics, data = analyse_bag(bag, trial_dir, plots=not (trial_dir / "errors.png").is_file())
        except (ValueError, OSError):
            rows.append((label, None, str(trial_dir)))
            continue
        rows.append((label, metrics, str(trial_dir)))
        runs.append((label, data, metrics))
    table = markdown_table(rows, [by_name[name].paper for name in names])
    variants = sorted({_variant(by_name[name], m) for name, (_, m, _) in zip(names, rows, strict=True) if m} - {""})
    figure = out / "comparison.png"
    if runs:
        plot_comparison(
            runs,
            figure,
            components=suite.figure_components,
            rows=suite.figure_rows,
            title=f"{suite.name}: virtual-frame error (grey: tolerance; red: drop)",
        )
    variant = "".join(f"\n**Variant** (parameters changed from the suite's definition): {v}\n" for v in variants)
    marker_file = out / "suite.json"
    marker = json.loads(marker_file.read_text()) if marker_file.is_file() else {"trials": list(names)}
    command = suite_command(suite.name, marker, [t.name for t in suite.trials])
    text = (
        f"{generated_by(command)}\n# suite {suite.name}\n\n{suite.description}\n{variant}\n{table}\n"
        f"![comparison]({figure.name})\n"
    )
    (out / "summary.md").write_text(text)
    return text + f"\n(written {out / 'summary.md'} and {figure})"
