"""The study scripts in blindgrasp_trials/tools are files, not package modules: load them by path."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

TOOLS = Path(__file__).resolve().parents[2] / "tools"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and process pools look the module up by name
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fast_trial() -> ModuleType:
    return _load("fast_trial")


@pytest.fixture(scope="module")
def sampled_stability() -> ModuleType:
    return _load("sampled_stability")


@pytest.fixture(scope="module")
def grasp_search() -> ModuleType:
    return _load("grasp_search")


@pytest.fixture(scope="module")
def bench_report() -> ModuleType:
    return _load("bench_report")
