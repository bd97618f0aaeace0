#!/usr/bin/env python3
"""Show that the tests catch broken safety and outcome code (issue 18's "done when").

Like tools/vcan/broken_encoding.py: clones the committed repository into a scratch directory,
applies one deliberate break there, runs the tests that exist to catch it with
``./blindgrasp test PATHS`` in the clone and expects them to fail. The work tree here is never
touched; the clone is removed.

Breaks (run all, or name some):
  verdict   metrics judge every trial a success (``success = True or ...``): the metrics tests on
            synthetic trials that did not keep the tolerance, drop or crash must fail.
  dither    one entry of the paper's dither table changed (index joint 1, a_j 0.0990 -> 0.0909):
            the test pinned to the paper's literal numbers must fail.
  shutdown  the driver's way out (``finish``, what Ctrl-C and every exit run) leaves the hand as it
            was: the in-process safety tests, which read the emulated hand's state, must fail.
  stop      the session's stop sends servo off and streaming off but no zero-torque frames first:
            the session test that reads the frames on the bus must fail.
  sets      a partial position set is counted but kept, so the next cycle's frames complete it
            (two cycles mixed into one sample): the scripted-bus accounting tests must fail.

    python3 tools/broken_outcomes.py             # exit 0: every break made its tests fail
    python3 tools/broken_outcomes.py dither -x   # one break, extra pytest arguments after it

The clone reuses this repository's virtual environment (BLINDGRASP_VENV); it builds its own install/.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Break:
    """One deliberate change: in ``path`` replace ``good`` (exactly once) by ``broken``; ``tests`` must fail."""

    path: str
    good: str
    broken: str
    tests: tuple[str, ...]


BREAKS: dict[str, Break] = {
    "verdict": Break(
        "src/blindgrasp_trials/blindgrasp_trials/analysis/metrics.py",
        'result["success"] = bool(',
        'result["success"] = True or bool(',
        ("src/blindgrasp_trials/test/test_metrics.py",),
    ),
    "dither": Break(
        "src/blindgrasp_controller/blindgrasp_controller/law/controller.py",
        '"index": (0.0990, 0.0873, 0.0936, 0.0828),',
        '"index": (0.0909, 0.0873, 0.0936, 0.0828),',
        ("src/blindgrasp_controller/test/test_dither_paper_table.py",),
    ),
    "shutdown": Break(
        "src/allegro_can_driver/allegro_can_driver/node.py",
        "            node.shutdown_hardware()  # zero torque and servo off whatever state we were in\n",
        "            pass  # broken: the hand is left as it was\n",
        ("src/allegro_can_driver/test/test_node_safety.py",),
    ),
    "stop": Break(
        "src/allegro_can_driver/allegro_can_driver/session.py",
        "        for frame in self._zero_frames:\n            self._send(frame)\n"
        "        self._send(codec.encode_servo_off",
        "        self._send(codec.encode_servo_off",
        ("src/allegro_can_driver/test/test_session.py::test_stop_sends_zero_torque_servo_off_and_streaming_off",),
    ),
    "sets": Break(
        "src/allegro_can_driver/allegro_can_driver/session.py",
        "            self.stats.incomplete_sets += 1\n            self._mask = 0\n",
        "            self.stats.incomplete_sets += 1\n",
        ("src/allegro_can_driver/test/test_session_scripted.py",),
    ),
}


def run_break(name: str, pytest_args: list[str], keep: bool) -> bool:
    """Clone, break, run the break's tests; True when they failed as they must."""
    brk = BREAKS[name]
    scratch = Path(tempfile.mkdtemp(prefix=f"blindgrasp-broken-{name}-"))
    clone = scratch / "repo"
    try:
        subprocess.run(["git", "clone", "--quiet", "--local", str(ROOT), str(clone)], check=True)
        target = clone / brk.path
        text = target.read_text()
        if text.count(brk.good) != 1:
            print(f"{name}: cannot find the line to break in {brk.path}; update BREAKS in {__file__}", file=sys.stderr)
            return False
        target.write_text(text.replace(brk.good, brk.broken))
        print(f"{name}: broke {brk.path} in the scratch clone {clone}:\n  - {brk.good}\n  + {brk.broken}", flush=True)
        env = dict(os.environ, BLINDGRASP_VENV=str(ROOT / ".venv"))
        started = time.monotonic()
        cmd = [str(clone / "blindgrasp"), "test", *brk.tests, *pytest_args]
        code = subprocess.run(cmd, cwd=clone, env=env, check=False).returncode
        seconds = time.monotonic() - started
    finally:
        if keep:
            print(f"kept {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    if code == 0:
        print(f"{name}: FAILURE OF THE TESTS: the broken change passed {', '.join(brk.tests)} ({seconds:.0f} s)")
        return False
    print(f"{name}: as it must, {', '.join(brk.tests)} failed on the broken change (exit code {code}, {seconds:.0f} s)")
    return True


def main(argv: list[str] | None = None) -> int:
    """Run the named breaks (default: all); exit 0 only if each made its tests fail."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("breaks", nargs="*", help=f"which breaks: {', '.join(BREAKS)} (default: all)")
    parser.add_argument("--keep", action="store_true", help="keep the scratch clones")
    args, pytest_args = parser.parse_known_args(argv)
    names = args.breaks or list(BREAKS)
    unknown = [n for n in names if n not in BREAKS]
    if unknown:
        parser.error(f"unknown break {', '.join(unknown)}; known: {', '.join(BREAKS)}")
    caught = [run_break(name, pytest_args, args.keep) for name in names]
    print(f"{sum(caught)} of {len(names)} breaks caught by the tests")
    return 0 if all(caught) else 1


if __name__ == "__main__":
    sys.exit(main())
