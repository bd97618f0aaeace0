"""Set-up, build and run environment of the blindgrasp colcon workspace (standard library only).

Two ways to get ROS 2 Jazzy:

* ``venv``: a virtual environment made from the pinned ``ros-jazzy-*`` wheels of the package index
  (machines without ROS). The venv is itself the ament prefix underlay.
* ``system``: ``/opt/ros/jazzy`` from apt (a lab PC). The venv is then made with
  ``--system-site-packages`` and only the stack's non-ROS requirements are installed into it.

``BLINDGRASP_ROS=venv|system`` overrides the automatic choice (system when
``/opt/ros/jazzy/setup.bash`` exists).

The stack's own requirements come in parts (``requirements/{hardware,sim,analysis,dev}.txt``;
``stack.txt`` includes them all). The set-up installs all of them unless
``BLINDGRASP_REQUIREMENTS`` names a subset, e.g. ``hardware`` on a lab PC that only drives the
real hand (no pybullet, no matplotlib) or ``hardware,dev`` to run the driver's tests there too.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SYSTEM_ROS = Path(os.environ.get("BLINDGRASP_SYSTEM_ROS", "/opt/ros/jazzy"))
VENV = Path(os.environ.get("BLINDGRASP_VENV", str(ROOT / ".venv")))
INSTALL = ROOT / "install"
BUILD = ROOT / "build"
LOG = ROOT / "log"
REQ_DIR = ROOT / "requirements"
REQ_ROS = REQ_DIR / "ros-wheels.txt"
REQ_STACK = REQ_DIR / "stack.txt"
CONSTRAINTS = REQ_DIR / "constraints.txt"
# The parts of stack.txt, in install order; hardware is in every selection.
REQ_PARTS = ("hardware", "sim", "analysis", "dev")
SETUP_STAMP = VENV / ".blindgrasp-setup.json"
BUILD_STAMP = INSTALL / ".blindgrasp-build.json"
# Bumped whenever the fix-up steps below change, so existing venvs get them.
SETUP_LOGIC_VERSION = 3

WHEEL_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
WHEEL_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
# Pythons with a pybullet wheel on the package index (3.2.7: cp311 only); elsewhere pip compiles it.
PYBULLET_WHEEL_PYTHONS = ((3, 11),)
APT_BUILD_TOOLS = "build-essential python3-dev"


class WorkspaceError(RuntimeError):
    """A set-up or build step failed; the message says which and why."""


def log(message: str) -> None:
    print(f"[blindgrasp] {message}", file=sys.stderr, flush=True)


def ros_mode() -> str:
    """Return ``"system"`` or ``"venv"``: where ROS 2 comes from."""
    forced = os.environ.get("BLINDGRASP_ROS", "").strip().lower()
    if forced in ("venv", "system"):
        return forced
    if forced:
        raise WorkspaceError(f"BLINDGRASP_ROS must be 'venv' or 'system', not {forced!r}")
    return "system" if (SYSTEM_ROS / "setup.bash").is_file() else "venv"


def venv_python() -> Path:
    return VENV / "bin" / "python"


def _digest(paths: Sequence[Path], extra: str = "") -> str:
    h = hashlib.sha256(extra.encode())
    for path in paths:
        h.update(str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path).encode())
        h.update(path.read_bytes() if path.exists() else b"<missing>")
    return h.hexdigest()


def requirement_selection() -> tuple[str, ...]:
    """Parts of the stack's requirements to install: ``BLINDGRASP_REQUIREMENTS`` (default all)."""
    text = os.environ.get("BLINDGRASP_REQUIREMENTS", "").strip().lower()
    if text in ("", "all", "stack"):
        return REQ_PARTS
    names = {n.strip() for n in text.replace("+", ",").split(",") if n.strip()}
    unknown = sorted(names - {*REQ_PARTS, "all"})
    if unknown:
        raise WorkspaceError(
            f"BLINDGRASP_REQUIREMENTS: unknown part(s) {', '.join(unknown)};"
            f" use 'all' or a comma-separated subset of {', '.join(REQ_PARTS)}"
        )
    if "all" in names:
        return REQ_PARTS
    return tuple(p for p in REQ_PARTS if p == "hardware" or p in names)


def requirement_files(path: Path, _seen: set[Path] | None = None) -> list[Path]:
    """``path`` and every file it includes (``-r``/``-c``, recursively), as pip resolves them."""
    seen = set() if _seen is None else _seen
    path = path.resolve()
    if path in seen:
        return []
    seen.add(path)
    found = [path]
    if not path.is_file():
        return found  # hashed as <missing>; pip reports the error
    for raw in path.read_text().splitlines():
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        first, rest = words[0], words[1:]
        for option in ("-r", "--requirement", "-c", "--constraint"):
            if first == option and rest:
                target = rest[0]
            elif first.startswith(option + "=") and option.startswith("--"):
                target = first.split("=", 1)[1]
            elif option in ("-r", "-c") and first.startswith(option) and len(first) > 2:
                target = first[2:]
            else:
                continue
            found += requirement_files(path.parent / target, seen)
            break
    return found


def _setup_files(mode: str) -> list[Path]:
    """Every requirement file the set-up may read: all of requirements/ and whatever they include."""
    roots = [*sorted(REQ_DIR.glob("*.txt")), REQ_STACK, CONSTRAINTS] + ([REQ_ROS] if mode == "venv" else [])
    seen: set[Path] = set()
    files = [f for root in roots for f in requirement_files(root, seen)]
    return sorted(files, key=lambda f: str(f.relative_to(ROOT)) if f.is_relative_to(ROOT) else str(f))


def _setup_digest(mode: str, selection: Sequence[str] | None = None) -> str:
    parts = ",".join(requirement_selection() if selection is None else selection)
    return _digest(_setup_files(mode), f"{mode}:{SETUP_LOGIC_VERSION}:{sys.version}:{SYSTEM_ROS}:{parts}")


def stack_requirement_args(selection: Sequence[str]) -> list[str]:
    """The pip arguments of the stack's own requirements: stack.txt itself, or the selected parts."""
    if tuple(selection) == REQ_PARTS:
        return ["-r", str(REQ_STACK)]
    return [arg for part in selection for arg in ("-r", str(REQ_DIR / f"{part}.txt"))]


def _read_json(path: Path) -> dict[str, object]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


@contextmanager
def _lock(name: str) -> Iterator[None]:
    """Serialise set-up and builds between concurrent invocations (tests, parallel trials)."""
    lock_dir = ROOT / ".blindgrasp-locks"
    lock_dir.mkdir(exist_ok=True)
    with open(lock_dir / name, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _run(cmd: Sequence[str], env: Mapping[str, str] | None = None, quiet: bool = False) -> None:
    log("$ " + " ".join(shlex.quote(c) for c in cmd))
    result = subprocess.run(  # noqa: PLW1510 - the exit code is checked below
        list(cmd),
        env=dict(env) if env is not None else None,
        cwd=ROOT,
        stdout=subprocess.PIPE if quiet else None,
        stderr=subprocess.STDOUT if quiet else None,
        text=True,
    )
    if result.returncode != 0:
        if quiet and result.stdout:
            print(result.stdout[-8000:], file=sys.stderr)
        raise WorkspaceError(f"command failed with exit code {result.returncode}: {cmd[0]} {cmd[1]}")


def setup(force: bool = False) -> bool:
    """Create or update the virtual environment; return True when something was done."""
    mode = ros_mode()
    selection = requirement_selection()
    digest = _setup_digest(mode, selection)
    if not force and _read_json(SETUP_STAMP).get("digest") == digest and venv_python().exists():
        return False
    with _lock("setup"):
        if not force and _read_json(SETUP_STAMP).get("digest") == digest and venv_python().exists():
            return False
        if sys.version_info[:2] != (3, 11) and mode == "venv":
            raise WorkspaceError(
                f"the ros-jazzy wheels are built for CPython 3.11; this is {sys.version.split()[0]}."
                " Run ./blindgrasp with python3.11."
            )
        compile_pybullet = "sim" in selection and _pybullet_needs_compiling()
        if compile_pybullet:
            problem = source_build_problem()
            if problem:
                raise WorkspaceError(problem)
        started = time.monotonic()
        log(f"setting up {VENV} (ROS from {'the ros-jazzy wheels' if mode == 'venv' else SYSTEM_ROS})")
        if selection != REQ_PARTS:
            log(f"requirements: {', '.join(selection)} only (BLINDGRASP_REQUIREMENTS); `test` needs all")
        if compile_pybullet:
            log(f"pybullet has no wheel for Python {sys.version.split()[0]}: pip compiles it (several minutes)")
        if not venv_python().exists():
            venv_args = [sys.executable, "-m", "venv"]
            if mode == "system":
                venv_args.append("--system-site-packages")
            _run([*venv_args, str(VENV)])
        pip = [str(venv_python()), "-m", "pip", "--disable-pip-version-check"]
        env = _pip_env()
        if mode == "venv":
            reqs = ["-c", str(CONSTRAINTS), "-r", str(REQ_ROS), *stack_requirement_args(selection)]
        else:
            reqs = stack_requirement_args(selection)  # numpy, rclpy and colcon come from apt
        _run([*pip, "install", "--quiet", *reqs], env=env, quiet=True)
        if mode == "venv":
            rewritten = fix_wheel_cmake_paths()
            log(f"rewrote the wheel builder's include paths in {rewritten} CMake files")
        stamp = {"digest": digest, "mode": mode, "requirements": list(selection), "seconds": time.monotonic() - started}
        SETUP_STAMP.write_text(json.dumps(stamp))
        log(f"set-up done in {time.monotonic() - started:.0f} s")
        return True


def _pinned_version(name: str) -> str | None:
    """The ``==`` pin of ``name`` in the stack's requirements (any part), or None."""
    for path in requirement_files(REQ_STACK):
        for raw in path.read_text().splitlines() if path.is_file() else []:
            spec = raw.split("#", 1)[0].replace(" ", "")
            if spec.lower().startswith(name.lower() + "=="):
                return spec.split("==", 1)[1]
    return None


def _pybullet_needs_compiling() -> bool:
    """True when pip would build pybullet from source: no wheel for this Python, pin not installed."""
    if sys.version_info[:2] in PYBULLET_WHEEL_PYTHONS:
        return False
    if not venv_python().exists():
        return True
    probe = subprocess.run(
        [str(venv_python()), "-c", "import importlib.metadata as m; print(m.version('pybullet'))"],
        capture_output=True,
        text=True,
        check=False,
        env=_pip_env(),
    )
    return probe.returncode != 0 or probe.stdout.strip() != _pinned_version("pybullet")


def missing_build_tools() -> list[str]:
    """What compiling a C/C++ extension for this interpreter lacks: the compilers pip uses, Python.h."""
    missing = []
    for var, kind, fallback in (("CC", "C", "cc"), ("CXX", "C++", "c++")):
        command = (os.environ.get(var) or sysconfig.get_config_var(var) or fallback).split()
        exe = command[0] if command else fallback
        if shutil.which(exe) is None:
            missing.append(f"a {kind} compiler ({exe})")
    header = Path(python_include()) / "Python.h"
    if not header.is_file():
        missing.append(f"the Python headers ({header})")
    return missing


def source_build_problem() -> str | None:
    """Why pybullet cannot be compiled here (the message names the apt packages), or None."""
    missing = missing_build_tools()
    if not missing:
        return None
    return (
        f"pybullet {_pinned_version('pybullet')} has no wheel for Python {sys.version.split()[0]}, so pip"
        f" would compile it from source, and {' and '.join(missing)} {'is' if len(missing) == 1 else 'are'}"
        f" missing. Install what is missing with `sudo apt install {APT_BUILD_TOOLS}`, or set up without the"
        " simulator: BLINDGRASP_REQUIREMENTS=hardware (add ,dev for the tests, ,analysis for report/plots)"
    )


def _pip_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env["PIP_NO_INPUT"] = "1"
    return env


def fix_wheel_cmake_paths() -> int:
    """Fix 2 of toolchain.md: point exported CMake files at this interpreter's headers."""
    probe = subprocess.run(
        [
            str(venv_python()),
            "-c",
            "import sysconfig, numpy; print(sysconfig.get_paths()['include']); print(numpy.get_include())",
        ],
        check=True,
        capture_output=True,
        text=True,
        env={**_pip_env(), "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1"},
    )
    python_include, numpy_include = probe.stdout.split()
    count = 0
    for path in (VENV / "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if WHEEL_PYTHON_INCLUDE in text or WHEEL_NUMPY_INCLUDE in text:
            path.write_text(
                text.replace(WHEEL_NUMPY_INCLUDE, numpy_include).replace(WHEEL_PYTHON_INCLUDE, python_include)
            )
            count += 1
    return count


def _prepend(env: dict[str, str], key: str, *paths: Path | str) -> None:
    parts = [str(p) for p in paths] + [p for p in env.get(key, "").split(os.pathsep) if p]
    seen: list[str] = []
    for part in parts:
        if part not in seen:
            seen.append(part)
    env[key] = os.pathsep.join(seen)


def _system_ros_env(base: Mapping[str, str]) -> dict[str, str]:
    script = f"set +u; source {shlex.quote(str(SYSTEM_ROS / 'setup.bash'))} >/dev/null 2>&1; env -0"
    out = subprocess.run(["bash", "-c", script], env=dict(base), capture_output=True, check=True).stdout
    return dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)


def runtime_env(base: Mapping[str, str] | None = None, with_workspace: bool = True) -> dict[str, str]:
    """Environment for ROS processes: ROS underlay, the venv, and the built workspace overlay.

    Computed directly rather than by sourcing install/setup.bash, which does not add the venv to
    AMENT_PREFIX_PATH (fix 1 of toolchain.md) and is not ``set -u`` safe.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("MPLBACKEND", "Agg")
    mode = ros_mode()
    if mode == "system":
        env = _system_ros_env(env)
    pyver = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    site = VENV / "lib" / pyver / "site-packages"
    env["VIRTUAL_ENV"] = str(VENV)
    _prepend(env, "PATH", VENV / "bin")
    if mode == "venv":
        _prepend(env, "AMENT_PREFIX_PATH", VENV)
        _prepend(env, "CMAKE_PREFIX_PATH", VENV)
        libs = [VENV / "lib", *sorted(site.glob("ros_*.libs"))]
        _prepend(env, "LD_LIBRARY_PATH", *libs)
        # The wheels' .pth would re-exec every Python once to set LD_LIBRARY_PATH: done here.
        env["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] = "1"
    if with_workspace and INSTALL.is_dir():
        for prefix in sorted(p for p in INSTALL.iterdir() if (p / "share" / p.name / "package.dsv").exists()):
            _apply_dsv(env, prefix, prefix / "share" / prefix.name / "package.dsv")
            # ament_cmake packages register their prefix only through .sh environment hooks.
            if (prefix / "share" / "ament_index").is_dir():
                _prepend(env, "AMENT_PREFIX_PATH", prefix)
    return env


def _apply_dsv(env: dict[str, str], prefix: Path, dsv: Path) -> None:
    """Apply a colcon environment hook file (the machine-readable twin of the .sh hooks)."""
    for line in dsv.read_text().splitlines():
        kind, _, rest = line.partition(";")
        if kind == "source":
            target = (prefix / rest).resolve() if not Path(rest).is_absolute() else Path(rest)
            if target.suffix == ".dsv" and target.exists():
                _apply_dsv(env, prefix, target)
        elif kind.startswith("prepend-non-duplicate"):
            name, _, value = rest.partition(";")
            for item in value.split(";") if value else [""]:
                path = prefix / item if item and not Path(item).is_absolute() else Path(item or prefix)
                if kind.endswith("-if-exists") and not path.exists():
                    continue
                _prepend(env, name, path)
        elif kind in ("set", "set-if-unset"):
            name, _, value = rest.partition(";")
            if kind == "set" or name not in env:
                env[name] = str(prefix / value) if value and (prefix / value).exists() else value


def _build_inputs() -> list[Path]:
    """Files whose change needs a colcon build (Python sources are symlink-installed)."""
    inputs = []
    for path in sorted((ROOT / "src").rglob("*")):
        if not path.is_file() or "__pycache__" in path.parts or path.suffix in (".pyc",):
            continue
        rel = path.relative_to(ROOT / "src")
        # Python modules inside a package need no rebuild; setup.py and launch/config files do.
        if path.suffix == ".py" and path.name != "setup.py" and "launch" not in rel.parts:
            continue
        inputs.append(path)
    return inputs


def build_needed() -> bool:
    stamp = _read_json(BUILD_STAMP)
    return stamp.get("digest") != _digest(_build_inputs(), ros_mode()) or not INSTALL.is_dir()


def build(extra_args: Sequence[str] = (), force: bool = False) -> bool:
    """Run colcon build when an input changed (or always with ``force``)."""
    setup()
    if not force and not extra_args and not build_needed():
        return False
    with _lock("build"):
        if not force and not extra_args and not build_needed():
            return False
        started = time.monotonic()
        digest = _digest(_build_inputs(), ros_mode())
        env = runtime_env(with_workspace=False)
        cmd = [
            # colcon run by the venv's interpreter, so installed console scripts get its shebang
            # (with apt ROS it imports apt's colcon through --system-site-packages).
            str(venv_python()),
            "-c",
            "import sys; from colcon_core.command import main; sys.exit(main())",
            "--log-base",
            str(LOG),
            "build",
            "--base-paths",
            str(ROOT / "src"),
            "--build-base",
            str(BUILD),
            "--install-base",
            str(INSTALL),
            "--symlink-install",
            # One broken package must not stop the others from building; the exit code still fails.
            "--continue-on-error",
            "--event-handlers",
            "console_direct-",
            "console_cohesion-",
            "status-",
            "summary+",
            "--metas",
            str(ROOT / "colcon.meta"),
            *extra_args,
        ]
        _run(cmd, env=env, quiet=True)
        INSTALL.mkdir(exist_ok=True)
        BUILD_STAMP.write_text(json.dumps({"digest": digest, "seconds": time.monotonic() - started}))
        log(f"colcon build done in {time.monotonic() - started:.0f} s")
        return True


COMPILED_SOURCE = ROOT / "src" / "blindgrasp_controller" / "blindgrasp_controller" / "compiled.py"
COMPILED_STAMP = INSTALL / ".blindgrasp-compiled.json"


def warm_compiled() -> None:
    """Compile the controller's numba kernels into their disk cache once per change of their source.

    The first compile takes seconds: done here, no node's start-up (and no test's timeout) waits for it.
    """
    if not COMPILED_SOURCE.is_file():
        return
    # A numba upgrade (constraints.txt) invalidates its cache too.
    digest = hashlib.sha256(COMPILED_SOURCE.read_bytes() + CONSTRAINTS.read_bytes()).hexdigest()
    if _read_json(COMPILED_STAMP).get("digest") == digest:
        return
    with _lock("compiled"):
        if _read_json(COMPILED_STAMP).get("digest") == digest:
            return
        started = time.monotonic()
        code = "from blindgrasp_controller import compiled; print(compiled.warm())"
        _run([str(venv_python()), "-c", code], env=runtime_env(), quiet=True)
        COMPILED_STAMP.write_text(json.dumps({"digest": digest}))
        log(f"controller kinematics compiled in {time.monotonic() - started:.0f} s (numba, cached on disk)")


def executable(package: str, name: str) -> Path:
    """Path of a package's console script, where ``ros2 run`` finds it (lib/<package>/<name>)."""
    path = INSTALL / package / "lib" / package / name
    if not path.exists():
        available = (
            sorted(p.name for p in (INSTALL / package / "lib" / package).glob("*"))
            if (INSTALL / package).exists()
            else []
        )
        if not (INSTALL / package).exists():
            packages = sorted(p.name for p in INSTALL.iterdir() if p.is_dir()) if INSTALL.is_dir() else []
            raise WorkspaceError(f"no package {package!r} in the workspace; packages: {', '.join(packages)}")
        raise WorkspaceError(f"package {package!r} has no executable {name!r}; executables: {', '.join(available)}")
    return path


def python_include() -> str:
    return sysconfig.get_paths()["include"]


def which(name: str) -> str | None:
    return shutil.which(name)
