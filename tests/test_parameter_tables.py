"""Every node's README parameter table names exactly the parameters its node declares, with their defaults."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pytest
from blindgrasp_bringup.parameters import Param

from allegro_can_driver.node import PARAMETERS as DRIVER
from blindgrasp_controller.params import PARAMS as CONTROLLER
from blindgrasp_sim.can_hand import CAN_PARAMETERS as CAN_HAND
from blindgrasp_sim.parameters import PARAMS as SIM

ROOT = Path(__file__).resolve().parents[1]
ROW = re.compile(r"^\|\s*`(?P<names>[a-z_0-9]+)`(?:,\s*`[a-z_0-9]+`)*\s*\|\s*(?P<default>[^|]*)\|")


def readme_rows(readme: Path) -> dict[str, str]:
    """Parameter name -> the default column, from the tables under the README's "## Parameters"."""
    text = readme.read_text()
    start = text.index("\n## Parameters")
    end = text.find("\n## ", start + 1)
    rows: dict[str, str] = {}
    for line in text[start : end if end > 0 else None].splitlines():
        m = ROW.match(line)
        if m is None:
            continue
        for name in re.findall(r"`([a-z_0-9]+)`", line.split("|")[1]):
            rows[name] = m["default"].strip()
    return rows


def _numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text.replace("_", ""))]


def shown_as(default: Any, cell: str) -> bool:
    """Whether a README default cell shows this default (numbers compared as numbers, words as words)."""
    if isinstance(default, bool):
        return cell.strip("` ").lower() == str(default).lower()
    if isinstance(default, str):
        return cell.strip("` ") in (default, f'"{default}"', "''", '""') if not default else default in cell
    if isinstance(default, list) and all(isinstance(v, str) for v in default):
        return all(v in cell for v in default)
    values = [float(v) for v in default] if isinstance(default, list) else [float(default)]
    shown = _numbers(cell)[: len(values)]
    return len(shown) == len(values) and all(
        math.isclose(a, b, rel_tol=1e-9) for a, b in zip(values, shown, strict=True)
    )


# Defaults too long for a table cell, named there by their source instead.
NAMED_DEFAULTS = {"dither_amplitude": "paper table", "dither_offset": "paper table"}

CASES = [
    ("src/blindgrasp_sim/README.md", {**SIM, **CAN_HAND}),
    ("src/blindgrasp_controller/README.md", CONTROLLER),
    ("src/allegro_can_driver/README.md", DRIVER),
]


@pytest.mark.parametrize(("readme", "table"), CASES, ids=[c[0].split("/")[1] for c in CASES])
def test_the_readme_table_is_the_declared_table(readme: str, table: dict[str, Param]) -> None:
    rows = readme_rows(ROOT / readme)
    assert set(rows) == set(table), {
        "undocumented": sorted(set(table) - set(rows)),
        "not declared": sorted(set(rows) - set(table)),
    }
    wrong = {
        name: (rows[name], table[name].default)
        for name in table
        if rows[name] != NAMED_DEFAULTS.get(name) and not shown_as(table[name].default, rows[name])
    }
    assert not wrong, wrong
