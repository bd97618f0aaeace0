"""The stack's requirements are split so that a PC that only drives the real hand needs no simulator or plots.

requirements/hardware.txt holds what the CAN driver, the controller and the hand description import
at run time; sim.txt, analysis.txt and dev.txt hold the rest; stack.txt is exactly their union. The
set-up (tools/workspace.py) installs all of it by default, a subset with BLINDGRASP_REQUIREMENTS,
and its stamp covers every requirement file.
"""

from __future__ import annotations

import ast
import importlib.metadata
import re
import shutil
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
REQ = ROOT / "requirements"
SRC = ROOT / "src"
sys.path.insert(0, str(ROOT / "tools"))

import workspace  # noqa: E402

PARTS = ("hardware", "sim", "analysis", "dev")
# Never on a hardware-only PC: pybullet compiles from source on Python 3.12, the others are heavy.
NOT_ON_HARDWARE = {"pybullet", "matplotlib", "rosbags"}
# The parts that must cover each package's run-time imports (trials' own modules import no pybullet).
COVERAGE = {
    "allegro_description": ("hardware",),
    "allegro_can_driver": ("hardware",),
    "blindgrasp_controller": ("hardware",),
    "blindgrasp_sim": ("hardware", "sim"),
    "blindgrasp_trials": ("hardware", "analysis"),
}
# Import name -> distribution, where they differ (or the module may not be installed here).
DISTRIBUTIONS = {"can": "python-can", "yaml": "pyyaml"}
# Provided by the ROS layer: apt's python3-numpy, or ros-wheels.txt in venv mode.
FROM_ROS_LAYER = {"numpy": "ros-wheels.txt"}
REQUIREMENT = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(\[[^\]]*\])?\s*(.*)$")


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def parse(path: Path) -> tuple[dict[str, str], list[Path]]:
    """A requirement file's own pins (canonical name -> specifier) and the files it includes."""
    pins: dict[str, str] = {}
    includes: list[Path] = []
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = re.split(r"(?:^|\s)#", raw, maxsplit=1)[0].strip()
        if not line:
            continue
        if line.startswith(("-r ", "--requirement ")):
            includes.append((path.parent / line.split(None, 1)[1]).resolve())
            continue
        match = REQUIREMENT.match(line)
        assert match, f"{path.name}:{number}: not a plain requirement: {raw!r}"
        name = canonical(match.group(1))
        assert name not in pins, f"{path.name}:{number}: {name} is listed twice"
        pins[name] = match.group(3).replace(" ", "")
    return pins, includes


def resolved(path: Path) -> dict[str, str]:
    """Pins of a file and everything it includes; a name pinned twice must be pinned alike."""
    pins, includes = parse(path)
    out = dict(pins)
    for include in includes:
        for name, spec in resolved(include).items():
            assert out.setdefault(name, spec) == spec, f"{name}: {out[name]} and {spec} via {path.name}"
    return out


def part(name: str) -> dict[str, str]:
    return resolved(REQ / f"{name}.txt")


def ros_modules() -> set[str]:
    """ROS packages: non-python3-* keys of the package.xml files and the ros-* wheels of the venv mode."""
    names: set[str] = set()
    for xml in SRC.glob("*/package.xml"):
        for element in ET.parse(xml).getroot():
            if element.tag.endswith("depend") and element.text and not element.text.startswith("python3-"):
                names.add(element.text.strip())
    for path in (REQ / "ros-wheels.txt", REQ / "constraints.txt"):
        for name in parse(path)[0]:
            if name.startswith("ros-"):
                names.add(name.removeprefix("ros-").removeprefix("jazzy-").replace("-", "_"))
    return names


def own_modules() -> set[str]:
    """The workspace's own packages (and the Python packages inside them)."""
    return {p.name for p in SRC.iterdir() if (p / "package.xml").exists()} | {
        p.parent.name for p in SRC.glob("*/*/__init__.py")
    }


def runtime_files(package: str) -> list[Path]:
    """A package's installed Python files (its module and launch files), without tests and benches."""
    root = SRC / package
    files = [*(root / package).rglob("*.py"), *(root / "launch").glob("*.py")]
    return sorted(p for p in files if "test" not in p.relative_to(root).parts and p.name != "bench.py")


def imported_modules(path: Path) -> set[str]:
    """Top-level names of every absolute import in a file (module level or inside functions)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def third_party_imports(package: str) -> dict[str, list[str]]:
    """Imported modules that are neither stdlib, ROS nor the workspace's own -> files importing them."""
    skip = set(sys.stdlib_module_names) | ros_modules() | own_modules()
    found: dict[str, list[str]] = {}
    for path in runtime_files(package):
        for module in sorted(imported_modules(path) - skip):
            found.setdefault(module, []).append(str(path.relative_to(ROOT)))
    return found


def distribution(module: str) -> str | None:
    if module in DISTRIBUTIONS:
        return DISTRIBUTIONS[module]
    dists = importlib.metadata.packages_distributions().get(module)
    return canonical(dists[0]) if dists else None


def test_each_part_holds_exact_pins_and_includes_nothing():
    for name in PARTS:
        pins, includes = parse(REQ / f"{name}.txt")
        assert pins, f"{name}.txt is empty"
        assert not includes, f"{name}.txt includes other files: the parts are the leaves"
        loose = {n: s for n, s in pins.items() if not re.fullmatch(r"==[A-Za-z0-9.+!-]+", s)}
        assert not loose, f"{name}.txt: not pinned with ==: {loose}"


def test_no_package_is_in_two_parts():
    seen: dict[str, str] = {}
    for name in PARTS:
        for dist in part(name):
            assert dist not in seen, f"{dist} is in both {seen[dist]}.txt and {name}.txt"
            seen[dist] = name


def test_stack_is_exactly_the_union_of_the_parts():
    pins, includes = parse(REQ / "stack.txt")
    assert not pins, f"stack.txt pins {sorted(pins)} itself: they belong in a part"
    expected = sorted((REQ / f"{n}.txt").resolve() for n in PARTS)
    assert sorted(includes) == expected, f"stack.txt must include exactly {[p.name for p in expected]}"
    union: dict[str, str] = {}
    for name in PARTS:
        union.update(part(name))
    assert resolved(REQ / "stack.txt") == union


def test_hardware_has_no_simulator_plots_or_dev_tools():
    hardware = set(part("hardware"))
    assert not hardware & NOT_ON_HARDWARE, f"hardware.txt has {sorted(hardware & NOT_ON_HARDWARE)}"
    others = {dist for name in PARTS if name != "hardware" for dist in part(name)}
    assert not hardware & others


@pytest.mark.parametrize("package", sorted(COVERAGE))
def test_every_runtime_import_is_in_its_requirements(package: str):
    allowed = {dist for name in COVERAGE[package] for dist in part(name)}
    imports = third_party_imports(package)
    assert runtime_files(package), f"no Python files found in src/{package}"
    problems = []
    for module, files in sorted(imports.items()):
        if module in FROM_ROS_LAYER:
            assert canonical(module) in parse(REQ / FROM_ROS_LAYER[module])[0], f"{module} not in ros-wheels.txt"
            continue
        dist = distribution(module)
        if dist is None:
            problems.append(f"{module} (imported by {files[0]}): unknown distribution, add it to DISTRIBUTIONS")
        elif dist not in allowed:
            parts = " + ".join(f"{n}.txt" for n in COVERAGE[package])
            problems.append(f"{module} (imported by {files[0]}): {dist} is not in {parts}")
    assert not problems, "\n".join(problems)


def test_the_hardware_packages_import_what_the_split_expects():
    # Guards the scan itself: a scan that finds nothing would pass every coverage check.
    assert "can" in third_party_imports("allegro_can_driver")
    assert "numpy" in third_party_imports("blindgrasp_controller")
    assert {"rclpy", "launch_ros", "rcl_interfaces"} <= ros_modules()


def test_a_package_pinned_in_two_files_has_one_pin():
    pins: dict[str, dict[str, str]] = {}
    for path in sorted(REQ.glob("*.txt")):
        for name, spec in parse(path)[0].items():
            pins.setdefault(name, {})[path.name] = spec
    differing = {name: files for name, files in pins.items() if len(set(files.values())) > 1}
    assert not differing, f"pinned differently: {differing}"


def test_the_setup_stamp_covers_every_requirement_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    shutil.copytree(REQ, tmp_path / "requirements")
    req = tmp_path / "requirements"
    for attr, value in {
        "ROOT": tmp_path,
        "REQ_DIR": req,
        "REQ_STACK": req / "stack.txt",
        "REQ_ROS": req / "ros-wheels.txt",
        "CONSTRAINTS": req / "constraints.txt",
    }.items():
        monkeypatch.setattr(workspace, attr, value)
    for mode in ("venv", "system"):
        assert set(workspace._setup_files(mode)) >= set(req.glob("*.txt"))
        before = workspace._setup_digest(mode, workspace.REQ_PARTS)
        for path in sorted(req.glob("*.txt")):
            text = path.read_text()
            path.write_text(text + "\n# changed\n")
            assert workspace._setup_digest(mode, workspace.REQ_PARTS) != before, f"{path.name} is not stamped"
            path.write_text(text)
        assert workspace._setup_digest(mode, workspace.REQ_PARTS) == before
        assert workspace._setup_digest(mode, ("hardware",)) != before
    # A file included from outside requirements/ is stamped too.
    (tmp_path / "extra.txt").write_text("tqdm==4.70.1\n")
    (req / "dev.txt").write_text((req / "dev.txt").read_text() + "-r ../extra.txt\n")
    assert (tmp_path / "extra.txt").resolve() in workspace._setup_files("system")


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("", PARTS),
        ("all", PARTS),
        ("hardware", ("hardware",)),
        ("dev", ("hardware", "dev")),
        ("dev, hardware", ("hardware", "dev")),
        ("hardware+analysis", ("hardware", "analysis")),
        ("HARDWARE,sim,analysis,dev", PARTS),
    ],
)
def test_requirement_selection(value: str, expected: tuple[str, ...], monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("BLINDGRASP_REQUIREMENTS", value)
    assert workspace.requirement_selection() == expected


def test_an_unknown_requirement_part_is_an_error(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("BLINDGRASP_REQUIREMENTS", "hardwre")
    with pytest.raises(workspace.WorkspaceError, match="hardwre"):
        workspace.requirement_selection()


def test_pip_gets_stack_txt_for_everything_and_the_parts_otherwise():
    assert workspace.stack_requirement_args(PARTS) == ["-r", str(workspace.REQ_STACK)]
    assert workspace.stack_requirement_args(("hardware", "dev")) == [
        "-r",
        str(REQ / "hardware.txt"),
        "-r",
        str(REQ / "dev.txt"),
    ]


def test_missing_build_tools_are_named_with_their_apt_packages(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-cc"))
    monkeypatch.setenv("CXX", str(tmp_path / "no-c++"))
    monkeypatch.setattr(workspace, "python_include", lambda: str(tmp_path))
    missing = workspace.missing_build_tools()
    assert len(missing) == 3, missing
    assert any("C++ compiler" in m for m in missing)
    assert any("Python.h" in m for m in missing)
    problem = workspace.source_build_problem()
    assert problem is not None
    assert "sudo apt install build-essential python3-dev" in problem
    assert "BLINDGRASP_REQUIREMENTS=hardware" in problem
    assert "pybullet 3.2.7" in problem


def test_build_tools_found_means_no_problem(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    (tmp_path / "Python.h").write_text("")
    monkeypatch.setenv("CC", sys.executable)  # any executable on disk stands in for a compiler
    monkeypatch.setenv("CXX", sys.executable)
    monkeypatch.setattr(workspace, "python_include", lambda: str(tmp_path))
    assert workspace.missing_build_tools() == []
    assert workspace.source_build_problem() is None
