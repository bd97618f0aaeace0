"""One closed-loop trial: simulator + controller as separate ROS processes, recorded and judged.

The runner does what a user at a lab PC would do: start ``blindgrasp_sim sim`` and
``blindgrasp_controller controller`` (their installed executables, parameters in YAML files),
wait for them, put the controller in HOLD while the simulator holds the object, then command the
reference through ``set_reference`` / ``set_mode``, record every trial topic into a rosbag2 bag,
stop both processes by PID and judge the bag.

Each trial runs on its own ROS_DOMAIN_ID (claimed with a lock file so parallel trials of this
machine never share one, and checked to be empty of other participants) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the user set a range.
"""

from __future__ import annotations

import fcntl
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import yaml

from blindgrasp_trials.analysis import analyse_bag, summary_text
from blindgrasp_trials.bagfile import TrialBagWriter
from blindgrasp_trials.protocol import ProtocolState, run_protocol
from blindgrasp_trials.suites import TrialSpec, WrenchPulse

DOMAIN_LOCK_DIR = Path(os.environ.get("BLINDGRASP_DOMAIN_LOCKS", "/tmp/blindgrasp-trial-domains"))
# Fast DDS: domain ids up to ~100 keep the participant ports below the ephemeral range.
DOMAIN_RANGE = (1, 100)
DOMAIN_MAX = 232  # the largest id Fast DDS can map to ports
CONTROL_PERIOD = 1.0 / 333.0
DOMAIN_SETTLE = 0.5  # s the recorder listens before judging the domain empty
ROS2_DAEMON_PREFIX = "_ros2cli_daemon"  # `ros2 daemon`'s node: harmless in a trial's domain


class TrialError(RuntimeError):
    """The trial could not be run (a process died, a service refused, time stood still)."""


class ProcessCrashError(TrialError):
    """A node process ended on its own while the trial ran (the runner signals them only in stop())."""

    def __init__(self, process: RosProcess) -> None:
        self.process = process.name
        self.exit_code = int(process.proc.returncode)
        self.description = exit_description(self.exit_code)
        super().__init__(f"{self.process} {self.description}:\n{process.tail()}")

    def record(self, sim_time: float | None, t0: float | None) -> dict[str, Any]:
        """The trial metadata's ``crashed`` entry."""
        signal_name = _signal_name(self.exit_code)
        return {
            "process": self.process,
            "exit_code": self.exit_code,
            "signal": signal_name,
            "description": self.description,
            "sim_time": sim_time,
            "time_after_reference": None if sim_time is None or t0 is None else sim_time - t0,
        }


def _signal_name(code: int) -> str | None:
    if code >= 0:
        return None
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def exit_description(code: int) -> str:
    """How a process ended, from its Popen return code (negative: killed by that signal)."""
    name = _signal_name(code)
    return f"was killed by {name} (exit code {code})" if name else f"exited with code {code}"


@dataclass
class TrialOutcome:
    """Where a trial's files are and what it measured."""

    out_dir: Path
    metrics: dict[str, Any]
    summary: str


# ----------------------------------------------------------------------------------------------
# Parameters of the two processes. The names are the simulator's and controller's own
# (src/blindgrasp_sim/config, src/blindgrasp_controller/config); this is the one place to adapt.


def sim_parameters(spec: TrialSpec) -> dict[str, Any]:
    """ROS parameters of the simulator node for this trial (lockstep, started paused)."""
    # A long lockstep timeout: on a loaded machine the controller may need more than the default
    # 0.5 s for an answer, and a tick that goes on without it makes the run depend on the load. A
    # controller that is really gone is caught by the runner's own stall check.
    params: dict[str, Any] = {
        "scenario": spec.scenario,
        "mode": "lockstep",
        "start_paused": True,
        "lockstep_timeout": 5.0,
    }
    if spec.mass is not None:
        params["mass"] = spec.mass
    if spec.friction is not None:
        params["friction"] = spec.friction
    if spec.hold_time is not None:
        params["hold_time"] = spec.hold_time
    # The motions the simulator's grasp planner keeps reachable (6 values per motion).
    params["reach"] = [float(v) for motion in spec.reach_motions for v in motion]
    params.update(spec.sim_params)
    return params


def controller_parameters(spec: TrialSpec) -> dict[str, Any]:
    """ROS parameters of the controller node for this trial (names of blindgrasp_controller/params.py)."""
    params: dict[str, Any] = {
        "controller": spec.controller,
        "gain_profile": spec.gain_profile,
        "nominal_object_mass": spec.mass_estimate,
        "dither_enabled": spec.dither,
        "ramp_duration": spec.ramp_time,
        "tolerance": list(spec.tolerance),
        "startup_mode": "OFF",  # the runner enters HOLD itself, while the simulator is paused
        # Everything but the simulator runs on simulated time (ros2-conventions.md): the controller's
        # stale-input watchdog must not fire while the runner holds the simulator paused, nor (within
        # the runner's own stall check) the wall-clock guard of a stopped simulated clock.
        "use_sim_time": True,
        "clock_wall_timeout": 60.0,
    }
    if spec.epsilon is not None:
        # The ε rule with the paper's simulation M̄, K1, K2 (the controller's custom_epsilon defaults).
        params["gain_profile"] = "custom_epsilon"
        params["epsilon"] = spec.epsilon
    params.update(spec.controller_params)
    return params


# ----------------------------------------------------------------------------------------------
# Domains and processes.


@contextmanager
def claimed_domain(requested: int | None = None) -> Iterator[int]:
    """A ROS_DOMAIN_ID held for the block: a lock file per id, so parallel trials never share one."""
    if requested is not None and not 0 <= requested <= DOMAIN_MAX:
        raise TrialError(f"ROS_DOMAIN_ID must be 0..{DOMAIN_MAX}, got {requested}")
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = [requested] if requested is not None else list(range(DOMAIN_RANGE[0], DOMAIN_RANGE[1] + 1))
    if requested is None:
        random.shuffle(candidates)
    for domain in candidates:
        handle = open(DOMAIN_LOCK_DIR / f"{domain}.lock", "w")  # noqa: SIM115 - held for the block
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise TrialError(f"no free ROS domain id (requested {requested}); locks in {DOMAIN_LOCK_DIR}")


def other_participants(nodes: Iterable[tuple[str, str]], own: str) -> list[str]:
    """Full names of the nodes that make a domain someone else's: all but our own one and `ros2 daemon`."""
    others = []
    own_seen = False
    for name, namespace in nodes:
        full = namespace.rstrip("/") + "/" + name
        if full == own and not own_seen:
            own_seen = True
        elif not name.startswith(ROS2_DAEMON_PREFIX):
            others.append(full)
    return sorted(others)


def trial_environment(domain: int) -> dict[str, str]:
    """The environment of the trial's processes."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def executable(package: str, name: str) -> Path:
    """Installed console script, where ``ros2 run`` finds it: <prefix>/lib/<package>/<name>."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix  # noqa: PLC0415

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise TrialError(f"package {package!r} is not installed: build the workspace (./blindgrasp build)") from None
    path = prefix / "lib" / package / name
    if not path.exists():
        raise TrialError(f"{path} is missing: {package} has no executable {name!r} (yet)")
    return path


def _config_file(package: str, name: str) -> Path | None:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory  # noqa: PLC0415

    try:
        path = Path(get_package_share_directory(package)) / "config" / name
    except PackageNotFoundError:
        return None
    return path if path.is_file() else None


class RosProcess:
    """A node process started like ``ros2 run``; output to a log file; stopped by its PID."""

    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log_path: Path) -> None:
        self.name = name
        self.cmd = cmd
        self.log_path = log_path
        self._log: TextIO = open(log_path, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, lines: int = 25) -> str:
        self._log.flush()
        text = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (the node's own clean shutdown), then SIGKILL after timeout; returns the exit code."""
        if self.proc.poll() is None:
            with suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                with suppress(ProcessLookupError):
                    os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        if not self._log.closed:
            self._log.close()
        return int(self.proc.returncode)


def _ros_value(value: Any) -> Any:
    """Rcl wants homogeneous arrays: a number list with any float becomes all floats."""
    if isinstance(value, list | tuple):
        items = [_ros_value(v) for v in value]
        if any(isinstance(v, float) for v in items) and all(isinstance(v, int | float) for v in items):
            return [float(v) for v in items]
        return items
    return value


def node_command(name: str, package: str, exe: str, *, params: dict[str, Any], out_dir: Path, config: str) -> list[str]:
    """The ``ros2 run``-like command line of a node; writes its parameter file <out_dir>/<name>_params.yaml.

    The package's own config/<config> comes first, the trial's file second (later files win).
    """
    params_path = out_dir / f"{name}_params.yaml"
    params_path.write_text(
        yaml.safe_dump({"/**": {"ros__parameters": {k: _ros_value(v) for k, v in params.items()}}}, sort_keys=True)
    )
    cmd = [str(executable(package, exe)), "--ros-args"]
    defaults = _config_file(package, config)
    if defaults is not None:
        cmd += ["--params-file", str(defaults)]
    cmd += ["--params-file", str(params_path)]
    return cmd


def _start(
    name: str, package: str, exe: str, *, params: dict[str, Any], out_dir: Path, env: dict[str, str], config: str
) -> RosProcess:
    cmd = node_command(name, package, exe, params=params, out_dir=out_dir, config=config)
    return RosProcess(name, cmd, env, out_dir / f"{name}.log")


# ----------------------------------------------------------------------------------------------
# The trial.


class _Session:
    """The runner's own ROS side: context, recorder node, service clients, executor."""

    def __init__(self, domain: int) -> None:
        import rclpy  # noqa: PLC0415 - ROS only when a trial runs
        from rclpy.context import Context  # noqa: PLC0415
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415
        from std_srvs.srv import SetBool  # noqa: PLC0415

        from blindgrasp_msgs.srv import SetControllerMode, SetReference, StepSimulation  # noqa: PLC0415
        from blindgrasp_trials.recorder import BagRecorder  # noqa: PLC0415

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = BagRecorder(None, context=self.context)  # records once record_into() is called
        # EventsExecutor: a third of the per-message cost of SingleThreadedExecutor (toolchain.md), which
        # matters at 6 topics x 333 Hz (or more: lockstep runs faster than real time when it can).
        # It hangs without a timeout, so it is only ever spun with one.
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.SetBool, self.SetControllerMode, self.SetReference = SetBool, SetControllerMode, SetReference
        self.StepSimulation = StepSimulation
        self.step = self.node.create_client(StepSimulation, "step")
        self.pause = self.node.create_client(SetBool, "pause")
        self.set_mode = self.node.create_client(SetControllerMode, "set_mode")
        self.set_reference = self.node.create_client(SetReference, "set_reference")

    def check_domain(self, domain: int) -> None:
        """Refuse a domain with other participants (the ros2 CLI daemon does not count)."""
        self.spin_until(lambda: False, DOMAIN_SETTLE, lambda: None)
        own = self.node.get_namespace().rstrip("/") + "/" + self.node.get_name()
        others = other_participants(self.node.get_node_names_and_namespaces(), own)
        if others:
            raise TrialError(f"ROS domain {domain} is in use by {', '.join(others)}: set another with --domain")

    def spin_until(self, predicate: Callable[[], bool], timeout: float, check: Callable[[], None]) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
            check()
        return predicate()

    def call(self, client: Any, request: Any, what: str, check: Callable[[], None], timeout: float = 20.0) -> Any:
        if not self.spin_until(client.service_is_ready, timeout, check):
            raise TrialError(f"service {client.srv_name} did not appear within {timeout:.0f} s ({what})")
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout, check):
            raise TrialError(f"{what}: no answer from {client.srv_name} within {timeout:.0f} s")
        return future.result()

    def close(self) -> None:
        import rclpy  # noqa: PLC0415

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class RosHand:
    """The protocol's TrialHand over ROS: the simulator's pause/step/apply_wrench, the controller's services."""

    def __init__(
        self, session: _Session, check: Callable[[], None], *, stall_timeout: float, bar: Any, duration: float
    ) -> None:
        self.S = session
        self.recorder = session.node
        self.check = check
        self.stall_timeout = stall_timeout
        self.bar = bar
        self.duration = duration
        self.t0: float | None = None
        self.track_wall = 0.0
        self._last_change = [time.monotonic(), self.recorder.sim_time]

    def _stalled(self) -> None:
        self.check()
        if self.recorder.sim_time != self._last_change[1]:
            self._last_change[:] = [time.monotonic(), self.recorder.sim_time]
        elif time.monotonic() - self._last_change[0] > self.stall_timeout:
            raise TrialError(f"simulated time stood still for {self.stall_timeout:.0f} s at {self.recorder.sim_time}")

    def pause(self) -> None:
        S = self.S
        answer = S.call(S.pause, S.SetBool.Request(data=True), "pause the simulator", self.check)
        if not answer.success:
            raise TrialError(f"the simulator refused to pause: {answer.message}")

    def _step(self, ticks: int, what: str) -> float:
        S = self.S
        stepped = S.call(S.step, S.StepSimulation.Request(ticks=ticks), what, self.check)
        if not stepped.success:
            raise TrialError(f"the simulator refused to step: {stepped.message}")
        # Wait until this tick's messages are in (the recorder tracks /clock and object_state).
        S.spin_until(lambda t=float(stepped.sim_time): self.recorder.caught_up(t), 10.0, self.check)
        return float(stepped.sim_time)

    def wait_for_controller(self) -> None:
        # The paused simulator published its first state once, possibly before the controller had
        # subscribed: step until the controller has answered a joint state.
        for _ in range(100):
            t_tick = self._step(1, "first tick")
            if self.S.spin_until(lambda t=t_tick: self.recorder.controller_stamp >= t - 1e-9, 2.0, self.check):
                return
        raise TrialError("the controller never answered a joint state (controller_state missing)")

    def hold(self) -> None:
        S = self.S
        hold = S.call(S.set_mode, S.SetControllerMode.Request(mode=1, reset_integrator=True), "HOLD", self.check)
        if not hold.success:
            raise TrialError(f"the controller refused HOLD: {hold.message}")

    def step(self) -> bool:
        self._step(1, "step through the start-up hold")
        return self.recorder.object_held is not False

    def sim_time(self) -> float:
        return float(self.recorder.sim_time or 0.0)

    def set_reference(self, spec: TrialSpec) -> tuple[list[float], list[float]]:
        S = self.S
        self.t0 = self.sim_time()
        request = S.SetReference.Request(frame=0, duration=float(spec.ramp_time))
        request.translation = [float(v) for v in spec.reference[:3]]
        request.rotation = [float(v) for v in spec.reference[3:]]
        request.tolerance = [float(v) for v in spec.tolerance]
        ref = S.call(S.set_reference, request, "set the reference", self.check)
        if not ref.accepted:
            raise TrialError(f"the controller refused the reference: {ref.message}")
        return list(ref.reference_goal), list(ref.tolerance)

    def track(self) -> None:
        S = self.S
        track = S.call(S.set_mode, S.SetControllerMode.Request(mode=2, reset_integrator=False), "TRACK", self.check)
        if not track.success:
            raise TrialError(f"the controller refused TRACK: {track.message}")

    def dropped(self) -> bool:
        return bool(self.recorder.object_dropped)

    def apply_wrench(self, pulse: WrenchPulse) -> None:
        from blindgrasp_msgs.srv import ApplyWrench  # noqa: PLC0415

        S = self.S
        client = getattr(self, "_wrench_client", None) or S.node.create_client(ApplyWrench, "apply_wrench")
        self._wrench_client = client
        request = ApplyWrench.Request(duration=float(pulse.duration))
        w = request.wrench
        w.force.x, w.force.y, w.force.z = pulse.force
        w.torque.x, w.torque.y, w.torque.z = pulse.torque
        answer = S.call(client, request, "apply the wrench", self.check)
        if not answer.success:
            raise TrialError(f"the simulator refused the wrench: {answer.message}")

    def run(self, until: float, stop: Callable[[float], bool], exact: bool) -> None:
        t0 = self.t0 if self.t0 is not None else self.sim_time()
        if exact:  # to the tick: step there (lockstep with the controller), a few ticks per call
            while self.sim_time() < until - 1e-9 and not stop(self.sim_time()):
                ticks = max(1, min(30, round((until - self.sim_time()) / CONTROL_PERIOD)))
                self._step(ticks, "step to a wrench pulse")
                self._update_bar(t0)
            return
        S = self.S

        def finished() -> bool:
            now = self.sim_time() or t0
            self._update_bar(t0)
            return stop(now) or now >= until

        S.call(S.pause, S.SetBool.Request(data=False), "start the manipulation", self.check)
        started = time.monotonic()
        S.spin_until(finished, float("inf"), self._stalled)
        self.track_wall += time.monotonic() - started

    def _update_bar(self, t0: float) -> None:
        now = self.sim_time()
        self.bar.update(max(0.0, min(now - t0, self.duration)) - self.bar.n)
        if self.recorder.object_dropped and not getattr(self, "_drop_shown", False):
            self._drop_shown = True
            self.bar.set_postfix_str(f"object dropped at {now - t0:.2f} s")


def run_trial(
    spec: TrialSpec,
    out_dir: Path,
    *,
    progress: bool = True,
    domain: int | None = None,
    startup_timeout: float = 90.0,
    stall_timeout: float = 60.0,
    stop_after_drop: bool = True,
) -> TrialOutcome:
    """Run one trial into out_dir (bag/, metrics.json, figures, logs); raises TrialError on failure.

    A run refused or failed before the manipulation started leaves no bag/ behind (so the same
    out_dir can be used again); a crash of a node while it ran ends the recording, which is judged
    with metrics["outcome"] == "cut_short".
    """
    bag_dir = out_dir / "bag"
    if bag_dir.exists():
        raise TrialError(f"{bag_dir} exists already: choose a new --out directory")
    made_out_dir = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    env_domain = os.environ.get("ROS_DOMAIN_ID")
    requested = domain if domain is not None else None
    try:
        with claimed_domain(requested) as dom:
            metadata = _record(
                spec,
                out_dir,
                bag_dir,
                dom,
                progress=progress,
                startup_timeout=startup_timeout,
                stall_timeout=stall_timeout,
                stop_after_drop=stop_after_drop,
            )
    except BaseException:
        if made_out_dir and not any(out_dir.iterdir()):
            out_dir.rmdir()  # refused before anything was written: leave no trace
        raise
    metadata["user_domain_id"] = env_domain
    metrics, _ = analyse_bag(bag_dir, out_dir)
    text = summary_text(metrics) + f"\n  files: {out_dir}/ (bag/, metrics.json, errors.png, torques.png, contacts.png)"
    (out_dir / "summary.txt").write_text(text + "\n")
    return TrialOutcome(out_dir, metrics, text)


def _record(
    spec: TrialSpec,
    out_dir: Path,
    bag_dir: Path,
    domain: int,
    *,
    progress: bool,
    startup_timeout: float,
    stall_timeout: float,
    stop_after_drop: bool,
) -> dict[str, Any]:
    env = trial_environment(domain)
    sim_params = sim_parameters(spec)
    ctrl_params = controller_parameters(spec)
    metadata: dict[str, Any] = {
        "spec": spec.to_dict(),
        "sim_parameters": sim_params,
        "controller_parameters": ctrl_params,
        "domain_id": domain,
        "discovery_range": env["ROS_AUTOMATIC_DISCOVERY_RANGE"],
        "host": socket.gethostname(),
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "runner": "blindgrasp_trials 0.1.0",
    }
    # The session joins the domain first: a domain that already has other participants is not ours.
    # The bag is created only once the domain is known to be free.
    session = _Session(domain)
    try:
        session.check_domain(domain)
        writer = TrialBagWriter(bag_dir, metadata)
    except BaseException:
        session.close()
        raise
    session.node.record_into(writer)
    procs: list[RosProcess] = []
    wall_start = time.monotonic()
    started = False  # the manipulation is running: from here on a crash cuts the trial short
    try:
        procs.append(
            _start("sim", "blindgrasp_sim", "sim", params=sim_params, out_dir=out_dir, env=env, config="sim.yaml")
        )
        procs.append(
            _start(
                "controller",
                "blindgrasp_controller",
                "controller",
                params=ctrl_params,
                out_dir=out_dir,
                env=env,
                config="controller.yaml",
            )
        )

        def check() -> None:
            for p in procs:
                if not p.alive():
                    raise ProcessCrashError(p)

        recorder = session.node
        S = session
        ready = S.spin_until(
            lambda: (
                S.pause.service_is_ready()
                and S.set_mode.service_is_ready()
                and S.set_reference.service_is_ready()
                and S.step.service_is_ready()
                and all(recorder.count_publishers(t) > 0 for t in ("joint_states", "controller_state", "object_state"))
            ),
            startup_timeout,
            check,
        )
        if not ready:
            raise TrialError(f"simulator/controller not up within {startup_timeout:.0f} s")
        bar = _progress(spec, progress)
        hand = RosHand(session, check, stall_timeout=stall_timeout, bar=bar, duration=spec.duration)
        state = ProtocolState()
        track_start = time.monotonic()
        try:
            run_protocol(hand, spec, stop_after_drop=stop_after_drop, state=state)
            S.spin_until(lambda: False, 0.2, check)
        except ProcessCrashError as crash:  # the recording so far is the trial, judged as cut short
            if not state.tracking:
                raise
            metadata["crashed"] = crash.record(recorder.sim_time, state.reference_time)
            bar.set_postfix_str(f"{crash.process} {crash.description}")
        finally:
            started = state.tracking  # TRACK was commanded: the recording is a trial from here on
            if state.tracking:
                metadata.update(
                    reference_time=state.reference_time,
                    release_time=state.release_time,
                    reference_goal=state.reference_goal,
                    tolerance_in_force=state.tolerance_in_force,
                    wrenches_applied=state.wrenches_applied,
                )
        track_wall = hand.track_wall or time.monotonic() - track_start
        t0 = state.reference_time or 0.0
        drop_seen: list[float | None] = [state.drop_seen]
        bar.close()
        metadata.update(
            end_time=recorder.sim_time,
            stopped_after_drop=drop_seen[0] is not None and stop_after_drop,
            wall_seconds=time.monotonic() - wall_start,
            manipulation_wall_seconds=track_wall,
            real_time_factor=((recorder.sim_time or t0) - t0) / track_wall if track_wall > 0 else None,
        )
    finally:
        codes = {p.name: p.stop() for p in reversed(procs)}
        metadata["exit_codes"] = codes
        metadata["recorded_counts"] = dict(writer.counts)
        writer.set_metadata(metadata)
        try:
            session.close()
        finally:
            writer.close()
            if not started:
                # Failed before the manipulation: no partial bag to block a rerun (this run made it).
                shutil.rmtree(bag_dir, ignore_errors=True)
        (out_dir / "trial.json").write_text(json.dumps(metadata, indent=2, default=str) + "\n")
    return metadata


class _NoBar:
    n = 0.0

    def update(self, value: float) -> None:
        self.n += value

    def set_postfix_str(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(spec: TrialSpec, enabled: bool) -> Any:
    if not enabled:
        return _NoBar()
    from tqdm import tqdm  # noqa: PLC0415

    return tqdm(
        total=spec.duration,
        unit="s",
        desc=f"{spec.name} (simulated time)",
        bar_format="{l_bar}{bar}| {n:.2f}/{total:.1f} s [{elapsed}<{remaining}]",
    )
