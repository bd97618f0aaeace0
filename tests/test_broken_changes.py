"""The deliberate breaks of tools/broken_outcomes.py and tools/vcan/broken_encoding.py still apply.

Running a break takes a scratch clone and a build (minutes: `python3 tools/broken_outcomes.py`), so
this suite does not run them; it checks what would make them prove nothing: the line to break is
gone or repeated (the tool would stop with "cannot find"), or the tests named to catch it moved.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import broken_outcomes  # noqa: E402
from vcan import broken_encoding  # noqa: E402


def _test_names(path: Path) -> set[str]:
    return {n.name for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.FunctionDef)}


def test_the_issue_asks_for_these_breaks():
    # shutdown path, set accounting, trial outcome, dither table (issue 18), zero torque on stop.
    assert set(broken_outcomes.BREAKS) == {"verdict", "dither", "shutdown", "stop", "sets"}


@pytest.mark.parametrize("name", sorted(broken_outcomes.BREAKS))
def test_each_break_finds_its_line_once_and_names_tests_that_exist(name):
    brk = broken_outcomes.BREAKS[name]
    text = (ROOT / brk.path).read_text()
    assert text.count(brk.good) == 1, f"{name}: the line to break is not in {brk.path} exactly once"
    assert brk.broken != brk.good
    broken = text.replace(brk.good, brk.broken)
    ast.parse(broken)  # the break is a change of behaviour, not a syntax error
    assert brk.tests
    for test in brk.tests:
        path, _, function = test.partition("::")
        assert (ROOT / path).is_file(), f"{name}: {path} is missing"
        if function:
            assert function in _test_names(ROOT / path), f"{name}: {test} is missing"


def test_the_torque_encoding_break_finds_its_line_once():
    text = (ROOT / broken_encoding.CODEC).read_text()
    assert text.count(broken_encoding.GOOD) == 1
    ast.parse(text.replace(broken_encoding.GOOD, broken_encoding.BROKEN))
