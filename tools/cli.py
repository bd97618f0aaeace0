"""Subcommands of ./blindgrasp (standard library only; everything else runs inside the venv)."""

from __future__ import annotations

import argparse
import os
import subprocess
import time
from collections.abc import Sequence

import workspace
from workspace import ROOT, WorkspaceError, log

# `./blindgrasp bench NAME` runs the `bench` executable of the package that owns NAME.
BENCH_PACKAGES = {
    "controller": "blindgrasp_controller",
    "sim": "blindgrasp_sim",
    "driver": "allegro_can_driver",
}
TRIAL_PACKAGE = "blindgrasp_trials"
PYTEST_NO_TESTS = 5


def _exec(cmd: Sequence[str], env: dict[str, str] | None = None) -> int:
    """Run a command in the workspace environment, forwarding Ctrl-C to it."""
    env = env if env is not None else workspace.runtime_env()
    proc = subprocess.Popen(list(cmd), env=env)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.send_signal(2)
        return proc.wait()


def _ready() -> None:
    workspace.setup()
    workspace.build()


def cmd_setup(args: argparse.Namespace) -> int:
    started = time.monotonic()
    changed = workspace.setup(force=args.force)
    state = "done" if changed else "up to date"
    log(f"setup {state} ({time.monotonic() - started:.1f} s, ROS from {workspace.ros_mode()})")
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    started = time.monotonic()
    changed = workspace.build(args.colcon_args, force=True)
    log(f"build {'done' if changed else 'up to date'} ({time.monotonic() - started:.1f} s)")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    _ready()
    return _exec([str(workspace.executable(args.package, args.executable)), *args.args])


def cmd_exec(args: argparse.Namespace) -> int:
    _ready()
    if not args.command:
        raise WorkspaceError("exec needs a command, e.g. ./blindgrasp exec python -c 'import rclpy'")
    return _exec(args.command)


def cmd_bench(args: argparse.Namespace) -> int:
    _ready()
    return _exec([str(workspace.executable(BENCH_PACKAGES[args.name], "bench")), *args.args])


def cmd_trial_tool(name: str):  # noqa: ANN201 - returns an argparse handler
    def handler(args: argparse.Namespace) -> int:
        _ready()
        return _exec([str(workspace.executable(TRIAL_PACKAGE, name)), *args.args])

    return handler


def cmd_demo(args: argparse.Namespace) -> int:
    _ready()
    trial_dir = workspace.INSTALL / TRIAL_PACKAGE / "lib" / TRIAL_PACKAGE
    if (trial_dir / "demo").exists():
        return _exec([str(trial_dir / "demo"), *args.args])
    log("the trial runner is not built yet: running the two-process ROS check instead")
    return _pytest(["tests/test_ros_interprocess.py"])


def _pytest(paths: Sequence[str], extra: Sequence[str] = ()) -> int:
    env = workspace.runtime_env()
    cmd = [str(workspace.venv_python()), "-m", "pytest", *paths, *extra]
    code = _exec(cmd, env=env)
    if code == PYTEST_NO_TESTS:
        log("pytest collected no tests: that is a failure")
        return 1
    return code


def cmd_test(args: argparse.Namespace) -> int:
    _ready()
    code = _pytest([], args.pytest_args)
    return code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="blindgrasp", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("setup", help="create/update the virtual environment (idempotent)")
    p.add_argument("--force", action="store_true", help="reinstall even when nothing changed")
    p.set_defaults(func=cmd_setup)

    p = sub.add_parser("build", help="colcon build the workspace (extra args go to colcon build)")
    p.add_argument("colcon_args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("test", help="run every test (pytest over src/*/test and tests/, lint included)")
    p.add_argument("pytest_args", nargs=argparse.REMAINDER, help="extra pytest arguments")
    p.set_defaults(func=cmd_test)

    p = sub.add_parser("demo", help="the main job: a simulated manipulation trial, recorded and plotted")
    p.add_argument("args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("bench", help="print speed figures of a component")
    p.add_argument("name", choices=sorted(BENCH_PACKAGES))
    p.add_argument("args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("run", help="what `ros2 run PACKAGE EXECUTABLE` does, without the ros2 CLI")
    p.add_argument("package")
    p.add_argument("executable")
    p.add_argument("args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("exec", help="run any command inside the workspace environment")
    p.add_argument("command", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_exec)

    for name, text in (
        ("trial", "run one closed-loop trial (see --help)"),
        ("suite", "run a named suite of trials in parallel"),
        ("report", "recompute metrics and plots from recorded bags"),
    ):
        p = sub.add_parser(name, help=text, add_help=False)
        p.add_argument("args", nargs=argparse.REMAINDER)
        p.set_defaults(func=cmd_trial_tool(name))
    return parser


def main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    os.chdir(ROOT)
    try:
        return int(args.func(args))
    except WorkspaceError as exc:
        log(f"error: {exc}")
        return 2
    except KeyboardInterrupt:
        return 130
