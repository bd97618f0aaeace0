"""One closed-loop trial: simulator + controller as separate ROS processes, recorded and judged.

The runner does what a user at a lab PC would do: start ``blindgrasp_sim sim`` and
``blindgrasp_controller controller`` (their installed executables, parameters in YAML files),
wait for them, put the controller in HOLD while the simulator holds the object, then command the
reference through ``set_reference`` / ``set_mode``, record every trial topic into a rosbag2 bag,
stop both processes by PID and judge the bag.

Each trial runs on its own ROS_DOMAIN_ID (claimed with a lock file so parallel trials of this
machine never share one, and checked to be empty of other participants) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the user set a range.

``hand="can"`` is the hardware rehearsal: instead of the simulator node the runner starts the
loopback CAN hub (``allegro_can_driver loopback_hub``, every frame logged to ``can.log``, faults
injected there), the emulated V4 whose joints are the simulator's world (``blindgrasp_sim
can_hand``), the real CAN driver (configured and activated at start) and the controller on wall
time. That path runs in real time (the hand streams at 333 Hz), not in lockstep: the protocol's
steps wait for the hand's periods instead of stepping a paused simulator.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, ClassVar, TextIO

import yaml

from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.law.controller import Mode
from blindgrasp_trials.analysis.trial import analyse_bag, summary_text
from blindgrasp_trials.bags.bagfile import TrialBagWriter
from blindgrasp_trials.campaigns.suites import TrialSpec, WrenchPulse
from blindgrasp_trials.orchestration.protocol import PREGRASP_POSTURE, ProtocolError, ProtocolState, run_protocol

DOMAIN_LOCK_DIR = Path(os.environ.get("BLINDGRASP_DOMAIN_LOCKS", "/tmp/blindgrasp-trial-domains"))
# Fast DDS: domain ids up to ~100 keep the participant ports below the ephemeral range.
DOMAIN_RANGE = (1, 100)
DOMAIN_MAX = 232  # the largest id Fast DDS can map to ports
DOMAIN_SETTLE = 0.5  # s the recorder listens before judging the domain empty
CHECK_PERIOD = 0.05  # s between two looks at the processes (and the progress bar) while spinning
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
    if spec.take_grasp:
        params["start"] = "open"  # the hand open at the pre-grasp, the object in its fixture until the grasp
    params.update(spec.sim_params)
    return params


HANDS = ("sim", "can")
# The simulator's clocking, which the emulated CAN hand (clocked by its own stream) does not have.
_SIM_CLOCKING = ("mode", "start_paused", "lockstep_timeout")
CAN_INTERFACE = "blindgrasp_loopback"


def can_hand_parameters(spec: TrialSpec, channel: str) -> dict[str, Any]:
    """ROS parameters of the emulated CAN hand: the simulator's world of this trial, on the hub at channel."""
    params = {k: v for k, v in sim_parameters(spec).items() if k not in _SIM_CLOCKING}
    # Real time on a shared machine: the ground truth at 111 Hz, tactile fingertips only for a
    # controller that uses them (the driver's joint_states stay at the hand's 333 Hz).
    params.update(interface=CAN_INTERFACE, channel=channel, truth_every=3)
    if spec.controller_params.get("task_frame") != "contacts":
        params.setdefault("tactile_enabled", False)
    return params


def driver_parameters(channel: str) -> dict[str, Any]:
    """ROS parameters of the CAN driver on the hub at channel: configured and activated at start."""
    return {"interface": CAN_INTERFACE, "channel": channel, "autostart": True}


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
    if spec.take_grasp:
        # A GRASP that finds nothing opens back to where it started, clear of the object in its fixture.
        params["grasp_open_posture"] = PREGRASP_POSTURE
    if spec.epsilon is not None:
        # The ε rule with the paper's simulation M̄, K1, K2 (the controller's custom_epsilon defaults).
        params["gain_profile"] = "custom_epsilon"
        params["epsilon"] = spec.epsilon
    params.update(spec.controller_params)
    return params


def pregrasp_posture_file(sim_params: dict[str, Any], ctrl_params: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    """The take-grasp trial's posture table: the controller's own plus the simulator's pre-grasp posture.

    Written to <out_dir>/postures.yaml and set as the controller's posture_file (ctrl_params is
    changed); returns the pre-grasp as trial metadata (posture, tips' back-off).
    """
    from blindgrasp_controller.postures import table_from  # noqa: PLC0415 - only for take-grasp trials
    from blindgrasp_sim.parameters import pregrasp_posture  # noqa: PLC0415

    pre = pregrasp_posture(sim_params)
    table = {name: [float(v) for v in q] for name, q in table_from(str(ctrl_params.get("posture_file", ""))).items()}
    table[PREGRASP_POSTURE] = pre.as_posture()
    path = out_dir / "postures.yaml"
    path.write_text(
        "# The controller's postures for this take-grasp trial: its table and the simulator's pre-grasp.\n"
        + yaml.safe_dump({"postures": table}, default_flow_style=None, sort_keys=False)
    )
    ctrl_params["posture_file"] = str(path)
    return {
        "posture": PREGRASP_POSTURE,
        "q": pre.as_posture(),
        "backoff": [float(v) for v in pre.backoff],
        "limit_margin": float(pre.limit_margin),
    }


def grasp_metadata(state: ProtocolState) -> dict[str, Any]:
    """The take-grasp part of a trial's metadata (empty for a trial that started from the formed grasp)."""
    if state.grasp_command_time is None:
        return {}
    return {
        "grasp_command_time": state.grasp_command_time,
        "grasp_hold_time": state.grasp_hold_time,
        "grasp_event": state.grasp_event,
    }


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


# The wall-clock CAN path (hub, emulated hand, driver, controller) runs round-robin real-time at this
# priority where the runner may (root or CAP_SYS_NICE), as a lab PC runs a hand's driver and
# controller: the recorder and other work then wait for it, not it for them (the kernel's RT
# throttling still leaves them 5 %). Measured on 2 cores, sphere over CAN: at nice -10 the controller
# skipped 7-21 % of the cycles and 0 of 3 runs kept the tolerance; round-robin, 1-8 % and 2 of 3.
# Else nice REAL_TIME_NICE, else the default.
REAL_TIME_PRIORITY = 20
REAL_TIME_NICE = -10


def _raise_priority() -> None:  # runs in the child between fork and exec
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(REAL_TIME_PRIORITY))
    except OSError:
        with suppress(OSError):
            os.nice(REAL_TIME_NICE)


class RosProcess:
    """A node process started like ``ros2 run``; output to a log file; stopped by its PID."""

    def __init__(
        self, name: str, cmd: list[str], env: dict[str, str], log_path: Path, *, real_time: bool = False
    ) -> None:
        self.name = name
        self.cmd = cmd
        self.log_path = log_path
        self._log: TextIO = open(log_path, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            cmd,
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_raise_priority if real_time else None,  # noqa: PLW1509 - no threads touched before exec
        )
        self.real_time = real_time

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
    name: str,
    package: str,
    exe: str,
    *,
    params: dict[str, Any],
    out_dir: Path,
    env: dict[str, str],
    config: str,
    real_time: bool = False,
) -> RosProcess:
    cmd = node_command(name, package, exe, params=params, out_dir=out_dir, config=config)
    return RosProcess(name, cmd, env, out_dir / f"{name}.log", real_time=real_time)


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
        from blindgrasp_trials.orchestration.recorder import BagRecorder  # noqa: PLC0415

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
        checked = 0.0
        while (now := time.monotonic()) < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)  # returns after one message: hundreds a second
            if now - checked >= CHECK_PERIOD:  # the processes' liveness: polling them per message costs a core's tenth
                checked = now
                check()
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
            if self.S.spin_until(lambda t=t_tick: self.recorder.controller_stamp >= t - 1e-9, 0.5, self.check):
                return
        raise TrialError("the controller never answered a joint state (controller_state missing)")

    def hold(self) -> None:
        S = self.S
        hold = S.call(
            S.set_mode, S.SetControllerMode.Request(mode=Mode.HOLD, reset_integrator=True), "HOLD", self.check
        )
        if not hold.success:
            raise TrialError(f"the controller refused HOLD: {hold.message}")

    def posture(self, name: str) -> None:
        S = self.S
        self.recorder.watch_controller = True  # the take-grasp sequence reads the controller's mode
        answer = S.call(
            S.set_mode, S.SetControllerMode.Request(mode=Mode.POSTURE, posture=name), f"POSTURE {name}", self.check
        )
        if not answer.success:
            raise TrialError(f"the controller refused POSTURE {name!r}: {answer.message}")

    def grasp(self) -> None:
        S = self.S
        self.recorder.watch_controller = True
        answer = S.call(S.set_mode, S.SetControllerMode.Request(mode=Mode.GRASP), "GRASP", self.check)
        if not answer.success:
            raise TrialError(f"the controller refused GRASP: {answer.message}")

    def controller_mode(self) -> tuple[int, str]:
        return self.recorder.controller_mode, self.recorder.controller_event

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
        track = S.call(
            S.set_mode, S.SetControllerMode.Request(mode=Mode.TRACK, reset_integrator=False), "TRACK", self.check
        )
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

        shown = [0.0]

        def finished() -> bool:
            now = self.sim_time() or t0
            if time.monotonic() - shown[0] >= CHECK_PERIOD:
                shown[0] = time.monotonic()
                self._update_bar(t0)
            return stop(now) or now >= until

        S.call(S.pause, S.SetBool.Request(data=False), "start the manipulation", self.check)
        started = time.monotonic()
        S.spin_until(finished, float("inf"), self._stalled)
        self._update_bar(t0)
        self.track_wall += time.monotonic() - started

    def _update_bar(self, t0: float) -> None:
        now = self.sim_time()
        self.bar.update(max(0.0, min(now - t0, self.duration)) - self.bar.n)
        if self.recorder.object_dropped and not getattr(self, "_drop_shown", False):
            self._drop_shown = True
            self.bar.set_postfix_str(f"object dropped at {now - t0:.2f} s")


class CanRosHand(RosHand):
    """The protocol's TrialHand over the CAN path: real time, the emulated hand's periods are the ticks.

    Nothing pauses: the world stands still until the controller takes the grasp (HOLD), then runs at
    333 Hz. "Stepping" waits for the hand's next object_state; the time is that message's stamp
    (wall time, the clock of the driver's joint_states too).
    """

    PROCESSES: ClassVar[dict[str, str]] = {"controller_dies": "controller", "hand_dies": "can_hand"}
    AFTER_KILL = 1.0  # s recorded after a fault killed a process (zero torque is due within 0.06 s)

    def __init__(
        self,
        session: _Session,
        check: Callable[[], None],
        *,
        hub: RosProcess,
        kill: Callable[[str], None],
        faults: Sequence[Any] = (),
        **kwargs: Any,
    ) -> None:
        super().__init__(session, check, **kwargs)
        self.hub, self.kill, self.faults = hub, kill, list(faults)
        self.armed_at: float | None = None
        self.end_at = math.inf  # wall time the run ends at (a killed process)

    def track(self) -> None:
        super().track()
        self.armed_at = time.time()  # the hub's fault times count from TRACK, as the process faults'
        with suppress(ProcessLookupError):
            os.kill(self.hub.proc.pid, signal.SIGUSR1)

    def _process_faults(self) -> None:
        if self.armed_at is None:
            return
        now = time.time()
        for fault in list(self.faults):
            if now >= self.armed_at + fault.at:
                self.faults.remove(fault)
                self.kill(self.PROCESSES[fault.name])
                self.end_at = min(self.end_at, now + self.AFTER_KILL)

    def _stalled(self) -> None:
        self.check()
        self._process_faults()
        if time.time() >= self.end_at:
            return
        if self.recorder.object_stamp != self._last_change[1]:
            self._last_change[:] = [time.monotonic(), self.recorder.object_stamp]
        elif time.monotonic() - self._last_change[0] > self.stall_timeout:
            raise TrialError(f"the emulated hand's object_state stood still for {self.stall_timeout:.0f} s")

    def pause(self) -> None:
        pass  # the CAN path cannot stop time; the world stands still until HOLD on its own

    def wait_for_controller(self) -> None:
        # The driver streams, the controller answers its joint states (in OFF: zero effort).
        if not self.S.spin_until(
            lambda: self.recorder.controller_stamp > 0.0 and self.recorder.object_stamp > 0.0, 30.0, self.check
        ):
            raise TrialError("no controller_state and object_state within 30 s (driver not streaming?)")

    def step(self) -> bool:
        before = self.recorder.object_stamp
        if not self.S.spin_until(lambda: self.recorder.object_stamp > before, 5.0, self.check):
            raise TrialError("the emulated hand published no object_state for 5 s")
        return self.recorder.object_held is not False

    def sim_time(self) -> float:
        return float(max(self.recorder.object_stamp, 0.0))

    def run(self, until: float, stop: Callable[[float], bool], exact: bool) -> None:
        t0 = self.t0 if self.t0 is not None else self.sim_time()

        def finished() -> bool:
            now = self.sim_time()
            self._update_bar(t0)
            if stop(now) or time.time() >= self.end_at:
                return True
            # A fault's time counts from TRACK in wall time, the trial's end from the reference in the
            # world's time: a TRACK call slow to answer (a loaded machine) must not end the trial
            # before a fault inside its duration has fired (end_at then gives it AFTER_KILL).
            return now >= until and not self.pending_faults(until - t0)

        started = time.monotonic()
        self.S.spin_until(finished, float("inf"), self._stalled)
        self.track_wall += time.monotonic() - started

    def pending_faults(self, duration: float) -> list[Any]:
        """The process faults not fired yet that are due within ``duration`` s of TRACK."""
        return [fault for fault in self.faults if fault.at < duration]


def run_trial(
    spec: TrialSpec,
    out_dir: Path,
    *,
    progress: bool = True,
    domain: int | None = None,
    startup_timeout: float = 90.0,
    stall_timeout: float = 60.0,
    stop_after_drop: bool = True,
    hand: str = "sim",
    faults: Sequence[Any] = (),
) -> TrialOutcome:
    """Run one trial into out_dir (bag/, metrics.json, figures, logs); raises TrialError on failure.

    hand: "sim" (the simulator node, lockstep) or "can" (the hardware rehearsal over the loopback CAN
    hub, real time). faults (``allegro_can_driver.faults.Fault``, hand "can" only): injected from
    TRACK on; each is judged against the frames on the wire into faults.json.

    A run refused or failed before the manipulation started leaves no bag/ behind (so the same
    out_dir can be used again); a crash of a node while it ran ends the recording, which is judged
    with metrics["outcome"] == "cut_short".
    """
    if hand not in HANDS:
        raise TrialError(f"hand must be one of {HANDS}, got {hand!r}")
    if faults and hand != "can":
        raise TrialError("faults are injected on the CAN path only (hand='can')")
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
                hand=hand,
                faults=list(faults),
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
    hand: str = "sim",
    faults: list[Any] | None = None,
) -> dict[str, Any]:
    env = trial_environment(domain)
    can = hand == "can"
    # The hub's socket: a short path of its own (a Unix socket path has at most 107 bytes).
    hub_dir = Path(tempfile.mkdtemp(prefix="blindgrasp-can-")) if can else None
    channel = str(hub_dir / "hub.sock") if hub_dir else ""
    sim_params = can_hand_parameters(spec, channel) if can else sim_parameters(spec)
    ctrl_params = controller_parameters(spec)
    if can:
        ctrl_params["use_sim_time"] = False  # the CAN path runs in wall time: no /clock
    if spec.take_grasp and can:
        raise TrialError("take_grasp needs the simulator node (the emulated CAN hand starts with the grasp formed)")
    pregrasp = pregrasp_posture_file(sim_params, ctrl_params, out_dir) if spec.take_grasp else None
    metadata: dict[str, Any] = {
        "spec": spec.to_dict(),
        "hand": hand,
        "sim_parameters": sim_params,
        "controller_parameters": ctrl_params,
        "domain_id": domain,
        "discovery_range": env["ROS_AUTOMATIC_DISCOVERY_RANGE"],
        "host": socket.gethostname(),
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "runner": "blindgrasp_trials 0.1.0",
    }
    if pregrasp is not None:
        metadata["pregrasp"] = pregrasp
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

    faults = list(faults or [])
    killed: dict[str, float] = {}  # processes a fault killed: name -> time.time()

    def check() -> None:
        for p in procs:
            if not p.alive() and p.name not in killed:
                raise ProcessCrashError(p)

    def kill(name: str) -> None:
        for p in procs:
            if p.name == name and p.alive():
                killed[name] = time.time()
                with suppress(ProcessLookupError):
                    os.kill(p.proc.pid, signal.SIGKILL)

    try:
        if can:
            assert hub_dir is not None
            metadata["driver_parameters"] = driver_parameters(channel)
            metadata["injected_faults"] = [f.to_dict() for f in faults]
            hub_arguments = [f"--fault={f.text()}" for f in faults if f.kind.where == "hub"]
            _start_can_path(procs, session, out_dir, env, channel, sim_params, hub_arguments, startup_timeout,
                            check)  # fmt: skip
        else:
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
                real_time=can,
            )
        )

        recorder = session.node
        S = session
        ready = S.spin_until(
            lambda: (
                (can or (S.pause.service_is_ready() and S.step.service_is_ready()))
                and S.set_mode.service_is_ready()
                and S.set_reference.service_is_ready()
                and all(recorder.count_publishers(t) > 0 for t in ("joint_states", "controller_state", "object_state"))
                # The controller's joint_states subscription beside the recorder's: it answers the first tick.
                and recorder.count_subscribers("joint_states") >= 2
            ),
            startup_timeout,
            check,
        )
        if not ready:
            raise TrialError(
                f"{'hand/driver' if can else 'simulator'}/controller not up within {startup_timeout:.0f} s"
            )
        bar = _progress(spec, progress)
        if can:
            hub = next(p for p in procs if p.name == "hub")
            trial_hand: RosHand = CanRosHand(
                session, check, stall_timeout=stall_timeout, bar=bar, duration=spec.duration, hub=hub, kill=kill,
                faults=[f for f in faults if f.kind.where == "process"],
            )  # fmt: skip
        else:
            trial_hand = RosHand(session, check, stall_timeout=stall_timeout, bar=bar, duration=spec.duration)
        state = ProtocolState()
        track_start = time.monotonic()
        try:
            run_protocol(
                trial_hand,
                spec,
                stop_after_drop=stop_after_drop,
                state=state,
                grasp_timeout=float(ctrl_params.get("grasp_timeout", 5.0)),
            )
            S.spin_until(lambda: False, 0.2, check)
        except ProtocolError as exc:
            raise TrialError(str(exc)) from None
        except ProcessCrashError as crash:  # the recording so far is the trial, judged as cut short
            if not state.tracking:
                raise
            metadata["crashed"] = crash.record(trial_hand.sim_time(), state.reference_time)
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
                    **grasp_metadata(state),
                )
        track_wall = trial_hand.track_wall or time.monotonic() - track_start
        t0 = state.reference_time or 0.0
        drop_seen: list[float | None] = [state.drop_seen]
        bar.close()
        metadata.update(
            end_time=trial_hand.sim_time() if can else recorder.sim_time,
            stopped_after_drop=drop_seen[0] is not None and stop_after_drop,
            wall_seconds=time.monotonic() - wall_start,
            manipulation_wall_seconds=track_wall,
            real_time_factor=((trial_hand.sim_time() or t0) - t0) / track_wall if track_wall > 0 else None,
        )
    finally:
        codes = {p.name: p.stop() for p in reversed(procs)}
        metadata["exit_codes"] = codes
        if can:
            metadata["killed_by_faults"] = dict(killed)
            with suppress(OSError, ValueError):
                metadata["faults"] = judge_faults(out_dir, faults, killed, getattr(trial_hand, "armed_at", None))
        metadata["recorded_counts"] = dict(writer.counts)
        writer.set_metadata(metadata)
        try:
            session.close()
        finally:
            writer.close()
            if not started:
                # Failed before the manipulation: no partial bag to block a rerun (this run made it).
                shutil.rmtree(bag_dir, ignore_errors=True)
            if hub_dir is not None:
                shutil.rmtree(hub_dir, ignore_errors=True)
        (out_dir / "trial.json").write_text(json.dumps(metadata, indent=2, default=str) + "\n")
    return metadata


def judge_faults(
    out_dir: Path, faults: Sequence[Any], killed: dict[str, float], armed_at: float | None
) -> list[dict[str, Any]]:
    """Each injected fault against the frames on the wire (can.log): written to faults.json, returned."""
    from allegro_can_driver.faults import judge, read_log  # noqa: PLC0415

    log = out_dir / "can.log"
    events_path = out_dir / "can_faults.json"
    events = json.loads(events_path.read_text()).get("events", []) if events_path.exists() else []
    frames = read_log(log.read_text().splitlines()) if log.exists() else []
    results = []
    for fault in faults:
        if fault.kind.where == "process":
            start = killed.get(CanRosHand.PROCESSES[fault.name])
            end = None
        else:
            starts = [e["time"] for e in events if e["fault"] == fault.text() and e["event"] == "start"]
            ends = [e["time"] for e in events if e["fault"] == fault.text() and e["event"] == "end"]
            start = starts[0] if starts else None
            end = ends[0] if ends else None
        if start is None:
            results.append({"fault": fault.text(), "injected": False, "kept_promise": False})
            continue
        result = judge(frames, fault, start, end)
        result.update(injected=True, start_after_track_s=None if armed_at is None else start - armed_at)
        results.append(result)
    (out_dir / "faults.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def _start_can_path(  # noqa: PLR0917 - one call site, the trial's own state
    procs: list[RosProcess],
    session: _Session,
    out_dir: Path,
    env: dict[str, str],
    channel: str,
    hand_params: dict[str, Any],
    hub_arguments: list[str],
    startup_timeout: float,
    check: Callable[[], None],
) -> None:
    """The hub, then the emulated hand (once the hub listens), then the driver (once the hand answers)."""
    hub_cmd = [
        str(executable("allegro_can_driver", "loopback_hub")),
        "--hub",
        channel,
        "--log",
        str(out_dir / "can.log"),
    ]
    hub_cmd += ["--events", str(out_dir / "can_faults.json"), *hub_arguments]
    procs.append(RosProcess("hub", hub_cmd, env, out_dir / "hub.log", real_time=True))
    if not session.spin_until(lambda: Path(channel).exists(), 10.0, check):
        raise TrialError(f"the loopback CAN hub did not listen on {channel} within 10 s")
    procs.append(
        _start("can_hand", "blindgrasp_sim", "can_hand", params=hand_params, out_dir=out_dir, env=env,
               config="can_hand.yaml", real_time=True)
    )  # fmt: skip
    # Its topics appear once it answers on the bus (after the grasp is formed): the driver may configure.
    if not session.spin_until(lambda: session.node.count_publishers("object_state") > 0, startup_timeout, check):
        raise TrialError(f"the emulated CAN hand was not up within {startup_timeout:.0f} s")
    procs.append(
        _start("driver", "allegro_can_driver", "driver", params=driver_parameters(channel), out_dir=out_dir, env=env,
               config="driver.yaml", real_time=True)
    )  # fmt: skip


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
