"""Subcommands of ./blindgrasp (standard library only; everything else runs inside the venv)."""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import workspace
from vcan import runner as vcan
from workspace import ROOT, WorkspaceError, log

# `./blindgrasp bench NAME` runs the `bench` executable of the package that owns NAME.
BENCH_PACKAGES = {
    "controller": "blindgrasp_controller",
    "sim": "blindgrasp_sim",
    "driver": "allegro_can_driver",
}
TRIAL_PACKAGE = "blindgrasp_trials"
PYTEST_NO_TESTS = 5
PYTEST_STOPPED = (2, 3, 4)  # interrupted, internal error, usage error: no point booting the guest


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
    workspace.warm_compiled()


def cmd_setup(args: argparse.Namespace) -> int:
    started = time.monotonic()
    changed = workspace.setup(force=args.force)
    state = "done" if changed else "up to date"
    parts = ", ".join(workspace.requirement_selection())
    log(f"setup {state} ({time.monotonic() - started:.1f} s, ROS from {workspace.ros_mode()}, requirements: {parts})")
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    started = time.monotonic()
    changed = workspace.build(args.colcon_args, force=True)
    workspace.warm_compiled()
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


def _pytest(paths: Sequence[str], extra: Sequence[str] = (), env_extra: dict[str, str] | None = None) -> int:
    env = {**workspace.runtime_env(), **(env_extra or {})}
    cmd = [str(workspace.venv_python()), "-m", "pytest", *paths, *extra]
    code = _exec(cmd, env=env)
    if code == PYTEST_NO_TESTS:
        log("pytest collected no tests: that is a failure")
        return 1
    return code


def in_ci() -> bool:
    """Whether this runs in CI (.ci/run's environment has CI=true): there every suite runs or fails."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes", "on")


def _vcan_part(pytest_args: Sequence[str]) -> tuple[str, str]:
    """How `test` covers the vcan suite: 'host', 'guest', 'guest-only', 'skip' or 'unselected'.

    'host': in the main run; 'guest': in qemu after it; 'skip': it should run but cannot or was
    switched off (a failure in CI, one skip otherwise); 'unselected': the test paths given leave
    it out (nothing to count).
    """
    suite = ROOT / vcan.SUITE
    paths = [(ROOT / a.split("::")[0]).resolve() for a in pytest_args if not a.startswith("-")]
    paths = [p for p in paths if p.exists()]
    if paths and not any(p == suite or p in suite.parents or suite in p.parents for p in paths):
        return "unselected", "the test paths given do not include it (./blindgrasp test-vcan runs it)"
    if os.environ.get("BLINDGRASP_VCAN", "").strip().lower() in ("0", "no", "off", "skip"):
        return "skip", "BLINDGRASP_VCAN is off"
    if not suite.is_dir():
        return "skip", f"there is no vcan suite ({vcan.SUITE})"
    only_suite = bool(paths) and all(p == suite or suite in p.parents for p in paths)
    host = vcan.host_can()
    if host.state == "ready":
        missing = vcan.missing_can_utils()
        if missing:
            return "skip", f"{host.reason}, but {' and '.join(missing)} missing (Debian package can-utils)"
        return "host", host.reason
    if host.state == "no-interface":
        return "skip", host.reason
    plan = vcan.guest_plan()
    if plan.possible:
        return "guest-only" if only_suite else "guest", f"{host.reason}: the suite runs in a qemu guest ({plan.reason})"
    return "skip", f"{host.reason}, and no qemu guest can be made: {plan.reason}"


def _junit_option(pytest_args: Sequence[str]) -> str | None:
    for i, arg in enumerate(pytest_args):
        for name in ("--junitxml", "--junit-xml"):
            if arg.startswith(name + "="):
                return arg.split("=", 1)[1]
            if arg == name and i + 1 < len(pytest_args):
                return pytest_args[i + 1]
    return None


def _has_marker_option(pytest_args: Sequence[str]) -> bool:
    return any(a == "-m" or (a.startswith("-m") and not a.startswith("--")) for a in pytest_args)


def _guest_timeout() -> float:
    text = os.environ.get("BLINDGRASP_VCAN_TIMEOUT", "")
    try:
        return float(text) if text else vcan.DEFAULT_TIMEOUT
    except ValueError as exc:
        raise WorkspaceError(f"BLINDGRASP_VCAN_TIMEOUT must be seconds, not {text!r}") from exc


def _run_vcan_guest(
    pytest_args: Sequence[str], interface: str, timeout: float, paths: Sequence[str] = (vcan.SUITE,)
) -> vcan.RunResult:
    try:
        return vcan.run_in_guest(
            workspace.venv_python(),
            workspace.runtime_env(),
            pytest_args=pytest_args,
            paths=paths,
            interface=interface,
            timeout=timeout,
        )
    except vcan.VcanError as exc:
        log(f"vcan guest: {exc}")
        return vcan.RunResult(1, vcan.Counts(failed=1), 0.0, "guest", str(exc))


def cmd_test(args: argparse.Namespace) -> int:
    _ready()
    if workspace.requirement_selection() != workspace.REQ_PARTS:
        log("BLINDGRASP_REQUIREMENTS leaves parts out: tests that import them fail (unset it for all)")
    extra = list(args.pytest_args)
    mode, reason = _vcan_part(extra)
    timeout = _guest_timeout()
    if mode == "guest" and not _has_marker_option(extra):
        extra = ["-m", "not vcan", *extra]  # they run in the guest, not skipped here as well
    code, counts = 0, vcan.Counts()
    if mode == "guest-only":
        log("only vcan tests were given: they all run in the guest")
    else:
        with tempfile.TemporaryDirectory(prefix="blindgrasp-test-") as tmp:
            junit = _junit_option(extra)
            if junit is None:
                junit = str(Path(tmp) / "main.xml")
                extra.append(f"--junitxml={junit}")
            # On a vcan host the suite runs here: a missing interface or can-utils fails, never skips.
            code = _pytest([], extra, {"BLINDGRASP_VCAN_REQUIRED": "1"} if mode == "host" else None)
            counts = vcan.read_junit(Path(junit)) or vcan.Counts()
        if code != 0 and counts.failed == 0:
            counts.failed = 1  # interrupted, internal error or no tests: never a clean line
        log(f"main suite: {counts.line()} (pytest exit code {code})")
    if mode == "guest" and code in PYTEST_STOPPED:
        log(f"vcan suite not run: the main run stopped (pytest exit code {code})")
    elif mode in ("guest", "guest-only"):
        log(f"vcan suite: {reason}")
        # Given only tests of the suite, the guest runs exactly those (with the options given).
        guest_args = (extra, ()) if mode == "guest-only" else ((), (vcan.SUITE,))
        guest = _run_vcan_guest(guest_args[0], vcan.DEFAULT_INTERFACE, timeout, paths=guest_args[1])
        log(f"vcan suite in the qemu guest: {guest.counts.line()} in {guest.seconds:.1f} s ({guest.note})")
        counts = counts + guest.counts
        code = code or guest.code
    elif mode == "host":
        log(f"vcan suite: ran in the main run ({reason})")
    elif mode == "unselected":
        log(f"vcan suite not run: {reason}")
    elif in_ci():
        log(f"vcan suite NOT RUN, a failure in CI (CI={os.environ['CI']}): {reason}")
        counts = counts + vcan.Counts(failed=1)
        code = code or 1
    else:
        log(f"vcan suite skipped (counted as 1 skipped in the total): {reason}")
        counts = counts + vcan.Counts(skipped=1)
    print(f"total: {counts.line()}", flush=True)
    return code


def _paths(pytest_args: Sequence[str]) -> tuple[str, ...]:
    """Test paths given: run those instead of the whole suite."""
    return () if any(Path(a.split("::")[0]).exists() for a in pytest_args) else (vcan.SUITE,)


def cmd_test_vcan(args: argparse.Namespace) -> int:
    _ready()
    host = vcan.host_can(args.interface)
    if host.state == "ready" and not args.guest:
        log(f"vcan suite on this host: {host.reason}")
        result = vcan.run_on_host(
            workspace.venv_python(), workspace.runtime_env(), args.pytest_args, args.interface, _paths(args.pytest_args)
        )
    else:
        if args.interface != vcan.DEFAULT_INTERFACE:
            raise WorkspaceError(f"{args.interface} is not usable here ({host.reason}); the guest has only vcan0")
        log(f"{host.reason}: running the vcan suite in a qemu guest")
        timeout = args.timeout or _guest_timeout()
        result = _run_vcan_guest(args.pytest_args, args.interface, timeout, _paths(args.pytest_args))
    log(f"vcan suite on the {result.where}: {result.counts.line()} in {result.seconds:.1f} s ({result.note})")
    print(f"vcan: {result.counts.line()}", flush=True)
    return result.code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="blindgrasp", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("setup", help="create/update the virtual environment (idempotent; see BLINDGRASP_REQUIREMENTS)")
    p.add_argument("--force", action="store_true", help="reinstall even when nothing changed")
    p.set_defaults(func=cmd_setup)

    p = sub.add_parser("build", help="colcon build the workspace (extra args go to colcon build)")
    p.add_argument("colcon_args", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("test", help="run every test (pytest over src/*/test and tests/, lint included)")
    p.add_argument("pytest_args", nargs=argparse.REMAINDER, help="extra pytest arguments")
    p.set_defaults(func=cmd_test)

    p = sub.add_parser(
        "test-vcan", help="the SocketCAN suite on a real vcan0: on this host, or in a qemu guest when it has none"
    )
    p.add_argument("--interface", default=vcan.DEFAULT_INTERFACE, help="CAN interface on this host (default vcan0)")
    p.add_argument("--guest", action="store_true", help="use the qemu guest even if this host has SocketCAN")
    p.add_argument("--timeout", type=float, default=0.0, help="bound of the guest run [s] (default 900)")
    p.add_argument("pytest_args", nargs=argparse.REMAINDER, help="extra pytest arguments")
    p.set_defaults(func=cmd_test_vcan)

    p = sub.add_parser(
        "demo", help="the main job: a simulated manipulation trial, recorded and plotted", add_help=False
    )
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

    p = sub.add_parser("exec", help="run any command inside the workspace environment", add_help=False)
    p.add_argument("command", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_exec)

    for name, text in (
        ("trial", "run one closed-loop trial (see --help)"),
        ("suite", "run a named suite of trials in parallel"),
        ("report", "recompute metrics and plots from recorded bags"),
        ("sweep", "robustness sweep: in-process trials on Dask, a fraction re-run as ROS processes"),
        ("rehearsal", "the CAN rehearsal: sphere on the simulator node and over CAN, one CAN trial per fault"),
    ):
        p = sub.add_parser(name, help=text, add_help=False)
        p.add_argument("args", nargs=argparse.REMAINDER)
        p.set_defaults(func=cmd_trial_tool(name))
    return parser


def main(argv: Sequence[str]) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(list(argv))
    if unknown:
        # argparse leaves options before the first positional out of REMAINDER: they belong to the
        # wrapped command (pytest's `test -x -k name`, `trial --help`), in order.
        passthrough = next((n for n in ("pytest_args", "args", "command", "colcon_args") if hasattr(args, n)), None)
        if passthrough is None:
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        setattr(args, passthrough, [*unknown, *getattr(args, passthrough)])
    os.chdir(ROOT)
    try:
        return int(args.func(args))
    except WorkspaceError as exc:
        log(f"error: {exc}")
        return 2
    except KeyboardInterrupt:
        return 130
