"""The package's layout keeps its promise: analysis, bags and campaigns import without rclpy."""

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import blindgrasp_trials

PURE = ("analysis", "bags", "campaigns")


def _modules(subpackage: str) -> list[str]:
    path = [str(Path(p) / subpackage) for p in blindgrasp_trials.__path__]
    return [f"blindgrasp_trials.{subpackage}.{m.name}" for m in pkgutil.iter_modules(path)]


def test_every_subpackage_has_modules():
    # Guards the scan: a scan that finds nothing would pass the import check below.
    for subpackage in (*PURE, "orchestration"):
        assert _modules(subpackage), f"no modules found in blindgrasp_trials/{subpackage}"


def test_pure_subpackages_import_without_rclpy():
    modules = [m for sub in PURE for m in _modules(sub)]
    code = (
        "import importlib, json, sys\n"
        f"loaded = {{m: (importlib.import_module(m), 'rclpy' in sys.modules)[1] for m in {modules!r}}}\n"
        "print(json.dumps(loaded))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = json.loads(out.splitlines()[-1])
    assert set(loaded) == set(modules)
    assert not any(loaded.values()), f"rclpy imported by {[m for m, r in loaded.items() if r]}"
