"""Run the SocketCAN test suite on a real vcan0: on the host when it has one, else in a qemu guest.

A machine whose kernel has no SocketCAN (like the project's build machines) boots a stock Debian
kernel under qemu with the host's root as its read-only root over 9p, so the guest runs the suite
against the project's own virtual environment; only a results share is writable. The facts this
rests on are in shared/reference/vcan-in-qemu.md; docs/vcan.md is the user documentation.

Standard library only: this runs before the virtual environment exists.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import platform
import re
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SUITE = "src/allegro_can_driver/test/vcan"
GUEST_INIT = Path(__file__).resolve().with_name("guest-init.sh")
DEFAULT_INTERFACE = "vcan0"
DEFAULT_TIMEOUT = 900.0
# Debian packages the guest needs, each with the file that shows it is installed.
PACKAGES: dict[str, str] = {
    "qemu-system-x86": "/usr/bin/qemu-system-x86_64",
    "linux-image-amd64": "/boot/vmlinuz-*",
    "kmod": "/usr/bin/kmod",
    "initramfs-tools": "/usr/sbin/mkinitramfs",
    "can-utils": "/usr/bin/candump",  # the suite checks frames with the real candump
}
# Debian's stock initrd lacks 9p: the private initramfs loads only these (MODULES=list).
GUEST_MODULES = ("virtio_pci", "9pnet", "9pnet_virtio", "9p")
GUEST_MEMORY_MB = 1024
# Environment passed into the guest: what the workspace's runtime environment sets, nothing else.
ENV_PREFIXES = ("ROS_", "RMW_", "AMENT_", "COLCON_", "BLINDGRASP_", "OPENBLAS_", "LC_", "FASTDDS_", "FASTRTPS_")
ENV_NAMES = frozenset(
    {
        "PATH",
        "PYTHONPATH",
        "LD_LIBRARY_PATH",
        "CMAKE_PREFIX_PATH",
        "VIRTUAL_ENV",
        "_ROS_WHEELS_BOOTSTRAP_COMPLETE",
        "PYTHONUNBUFFERED",
        "MPLBACKEND",
        "LANG",
        "CI",
    }
)


class VcanError(RuntimeError):
    """The guest could not be prepared or run; the message says why."""


def log(message: str) -> None:
    print(f"[blindgrasp] vcan: {message}", file=sys.stderr, flush=True)


@dataclass
class Counts:
    """Test counts of one pytest run, read from its JUnit XML report."""

    passed: int = 0
    failed: int = 0
    skipped: int = 0

    def __add__(self, other: Counts) -> Counts:
        return Counts(self.passed + other.passed, self.failed + other.failed, self.skipped + other.skipped)

    def line(self) -> str:
        """The pytest-style closing line CI reads: 'N passed, N failed, N skipped'."""
        return f"{self.passed} passed, {self.failed} failed, {self.skipped} skipped"


@dataclass
class RunResult:
    """Outcome of one vcan suite run."""

    code: int
    counts: Counts
    seconds: float
    where: str  # "host" or "guest"
    note: str = ""


def read_junit(path: Path) -> Counts | None:
    """Counts from a pytest --junitxml report; None when it is missing or unreadable."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return None
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    total = Counts()
    for suite in suites:
        tests, errors, failures, skipped = (int(suite.get(k, "0")) for k in ("tests", "errors", "failures", "skipped"))
        total = total + Counts(tests - errors - failures - skipped, errors + failures, skipped)
    return total


# --- the host ---------------------------------------------------------------------------------


@dataclass
class HostCan:
    """What the host offers: 'ready' (SocketCAN and the interface up), 'no-interface', 'no-socketcan'."""

    state: str
    reason: str


def host_can(interface: str = DEFAULT_INTERFACE) -> HostCan:
    """Whether this kernel has SocketCAN and ``interface`` exists, is up and can be bound."""
    if not hasattr(socket, "AF_CAN"):
        return HostCan("no-socketcan", "this Python has no AF_CAN")
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        return HostCan("no-socketcan", f"this kernel has no SocketCAN (AF_CAN socket: {exc.strerror})")
    with sock:
        hint = (
            f"on a lab PC: sudo modprobe vcan && sudo ip link add dev {interface} type vcan"
            f" && sudo ip link set {interface} up"
        )
        flags = Path("/sys/class/net") / interface / "flags"
        if not flags.exists():
            return HostCan("no-interface", f"SocketCAN works but there is no {interface} ({hint})")
        if not int(flags.read_text().strip(), 16) & 0x1:  # IFF_UP
            return HostCan("no-interface", f"{interface} is down (sudo ip link set {interface} up)")
        try:
            sock.bind((interface,))
        except OSError as exc:
            return HostCan("no-interface", f"cannot bind a CAN socket to {interface}: {exc.strerror}")
    return HostCan("ready", f"SocketCAN with {interface} up on this host")


def missing_can_utils() -> list[str]:
    """can-utils programs the suite drives (candump records the wire, cangen is another sender) not on PATH."""
    return [name for name in ("candump", "cangen") if shutil.which(name) is None]


def _version_key(text: str) -> list[tuple[int, int | str]]:
    return [(0, int(p)) if p.isdigit() else (1, p) for p in re.split(r"[.\-+~]", text)]


def find_kernel() -> tuple[str, Path] | None:
    """The newest kernel in /boot whose modules include vcan: (version, vmlinuz)."""
    found = []
    for vmlinuz in Path("/boot").glob("vmlinuz-*"):
        version = vmlinuz.name.removeprefix("vmlinuz-")
        modules = Path("/lib/modules") / version
        if (modules / "modules.dep").exists() and any((modules / "kernel/drivers/net/can").glob("vcan.ko*")):
            found.append((version, vmlinuz))
    return max(found, key=lambda item: _version_key(item[0])) if found else None


def missing_packages() -> list[str]:
    """The Debian packages of PACKAGES whose marker file is absent."""
    missing = []
    for package, marker in PACKAGES.items():
        present = find_kernel() is not None if "*" in marker else Path(marker).exists()
        if not present:
            missing.append(package)
    return missing


@dataclass
class GuestPlan:
    """Whether the guest can be prepared here, and what that needs."""

    possible: bool
    reason: str
    install: list[str]


def guest_plan() -> GuestPlan:
    """Decide, without changing anything, whether this machine can boot the vcan guest."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return GuestPlan(False, f"the qemu guest needs an x86_64 Linux host, not {platform.machine()}", [])
    if " " in str(GUEST_INIT) or " " in str(ROOT):
        return GuestPlan(False, f"the repository path {ROOT} has a space: the kernel command line cannot carry it", [])
    missing = missing_packages()
    if missing:
        if os.geteuid() != 0:
            return GuestPlan(False, f"not root, so the missing Debian packages cannot be installed: {missing}", missing)
        if shutil.which("apt-get") is None:
            return GuestPlan(False, f"no apt-get to install the missing packages {missing}", missing)
        return GuestPlan(True, f"will install the Debian packages {', '.join(missing)}", missing)
    kernel = find_kernel()
    assert kernel is not None  # missing_packages() checked it
    if not os.access(kernel[1], os.R_OK):
        return GuestPlan(False, f"{kernel[1]} is not readable (Debian makes it root-only): run as root", [])
    return GuestPlan(True, f"qemu with kernel {kernel[0]}", [])


@contextlib.contextmanager
def _lock(path: Path) -> Iterator[None]:
    """An exclusive lock between concurrent runners (apt and the initramfs cache)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def cache_dir() -> Path:
    """Where the private initramfs images live: outside the repository, reused between runs."""
    explicit = os.environ.get("BLINDGRASP_VCAN_CACHE")
    if explicit:
        return Path(explicit)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "blindgrasp" / "vcan"


def install_packages(packages: Sequence[str]) -> float:
    """Install Debian packages with apt-get (root only); return the seconds it took."""
    if not packages:
        return 0.0
    started = time.monotonic()
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    # The kernel package's hook honours INITRD=No: no stock initrd is built in /boot for nothing
    # (the guest uses the private initramfs); that saves most of the install time.
    env["INITRD"] = "No"
    with _lock(cache_dir() / "apt.lock"):
        still = [p for p in packages if p in missing_packages()]
        if not still:
            return time.monotonic() - started
        log(f"installing Debian packages for the qemu guest: {' '.join(still)} (about 85 MB, once per machine)")
        unknown = [
            p
            for p in still
            if subprocess.run(["apt-cache", "show", p], capture_output=True, check=False).returncode != 0
        ]
        if unknown:
            log(f"apt-get update (the package lists do not know {', '.join(unknown)})")
            _run(["apt-get", "update", "-q"], env)
        _run(["apt-get", "install", "-y", "-q", "--no-install-recommends", *still], env)
    left = missing_packages()
    if left:
        raise VcanError(f"apt-get install finished but these are still missing: {left}")
    seconds = time.monotonic() - started
    log(f"installed {' '.join(still)} in {seconds:.0f} s")
    return seconds


def _run(cmd: Sequence[str], env: Mapping[str, str] | None = None) -> None:
    result = subprocess.run(list(cmd), env=dict(env) if env else None, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        tail = (result.stdout + result.stderr)[-4000:]
        raise VcanError(f"{shlex.join(cmd)} failed with exit code {result.returncode}:\n{tail}")


def build_initramfs(version: str) -> Path:
    """The private initramfs for ``version`` (cached, keyed by kernel version and module list).

    A copy of /etc/initramfs-tools with MODULES=list and the 9p/virtio modules: the host's
    /etc and /boot stay untouched.
    """
    conf_src = Path("/etc/initramfs-tools")
    digest = hashlib.sha256(repr((version, GUEST_MODULES)).encode())
    for path in sorted(conf_src.rglob("*")):
        if path.is_file():
            digest.update(str(path).encode() + path.read_bytes())
    target = cache_dir() / version / f"initrd-{digest.hexdigest()[:12]}.img"
    if target.exists():
        return target
    with _lock(cache_dir() / "initramfs.lock"):
        if target.exists():
            return target
        started = time.monotonic()
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="initramfs-", dir=target.parent) as tmp:
            conf = Path(tmp) / "conf"
            shutil.copytree(conf_src, conf, symlinks=True)
            conf_file = conf / "initramfs.conf"
            text = re.sub(r"(?m)^MODULES=.*$", "MODULES=list", conf_file.read_text())
            conf_file.write_text(text if "MODULES=list" in text else text + "\nMODULES=list\n")
            with open(conf / "modules", "a") as modules:
                modules.write("\n" + "\n".join(GUEST_MODULES) + "\n")
            image = Path(tmp) / "initrd.img"
            _run(["mkinitramfs", "-d", str(conf), "-o", str(image), version])
            os.replace(image, target)
        for old in target.parent.glob("initrd-*.img"):
            if old != target:
                old.unlink(missing_ok=True)
        size = target.stat().st_size / 1e6
        log(f"built the guest initramfs {target} ({size:.1f} MB, {time.monotonic() - started:.1f} s)")
    return target


def guest_env(base: Mapping[str, str], interface: str) -> dict[str, str]:
    """The environment of the tests inside the guest: the workspace's, with a writable HOME/TMPDIR."""
    env = {
        k: v
        for k, v in base.items()
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", k) and (k in ENV_NAMES or k.startswith(ENV_PREFIXES))
    }
    env.update(
        HOME="/run/home",
        TMPDIR="/run/tmp",
        PYTHONDONTWRITEBYTECODE="1",
        BLINDGRASP_VCAN_INTERFACE=interface,
        BLINDGRASP_VCAN_REQUIRED="1",
        BLINDGRASP_VCAN_GUEST="1",
        # The trial runner's domain locks (the tests' conftest claims domains with them): /tmp is read-only here.
        BLINDGRASP_DOMAIN_LOCKS="/run/tmp/blindgrasp-trial-domains",
    )
    return env


def pytest_command(python: Path, junit: str, pytest_args: Sequence[str], paths: Sequence[str] = (SUITE,)) -> list[str]:
    """The suite's pytest command line (only tests marked vcan, no cache written)."""
    fixed = ["-m", "pytest", *paths, "-m", "vcan", "-p", "no:cacheprovider", f"--junitxml={junit}"]
    return [str(python), *fixed, *pytest_args]


def _stream(pipe: object, tail: deque[str], echo: bool) -> None:
    for raw in iter(pipe.readline, b""):  # type: ignore[attr-defined]
        line = raw.decode(errors="replace").rstrip("\r\n").replace("\r", "")
        tail.append(line)
        if echo:
            print(line, flush=True)


def run_in_guest(
    python: Path,
    env: Mapping[str, str],
    *,
    pytest_args: Sequence[str] = (),
    paths: Sequence[str] = (SUITE,),
    interface: str = DEFAULT_INTERFACE,
    timeout: float = DEFAULT_TIMEOUT,
    echo: bool = True,
) -> RunResult:
    """Prepare and boot the guest, run the suite (or ``paths`` in it) inside, return its pytest result."""
    started = time.monotonic()
    plan = guest_plan()
    if not plan.possible:
        raise VcanError(plan.reason)
    if not os.access(GUEST_INIT, os.X_OK):
        raise VcanError(f"{GUEST_INIT} is not executable (chmod +x it)")
    install_seconds = install_packages(plan.install)
    kernel = find_kernel()
    if kernel is None:
        raise VcanError("no kernel with the vcan module in /boot after installing linux-image-amd64")
    version, vmlinuz = kernel
    initrd = build_initramfs(version)
    qemu = shutil.which("qemu-system-x86_64") or "/usr/bin/qemu-system-x86_64"
    with tempfile.TemporaryDirectory(prefix="blindgrasp-vcan-") as results_dir:
        results = Path(results_dir)
        job = [f"export {k}={shlex.quote(v)}" for k, v in sorted(guest_env(env, interface).items())]
        pytest = pytest_command(python, "/run/results/junit.xml", pytest_args, paths)
        job += [f"cd {shlex.quote(str(ROOT))}", "exec " + shlex.join(pytest)]
        (results / "job.sh").write_text("\n".join(job) + "\n")
        cmdline = (
            "console=ttyS0 root=hostroot rootfstype=9p"
            " rootflags=trans=virtio,version=9p2000.L,msize=262144,cache=loose ro"
            f" init={GUEST_INIT} panic=-1 quiet"
        )
        cmd = [
            qemu,
            "-accel",
            "tcg,thread=multi",  # /dev/kvm here is not usable for this (vcan-in-qemu.md)
            "-cpu",
            "max",
            "-m",
            str(GUEST_MEMORY_MB),
            "-smp",
            "2",
            "-nodefaults",
            "-no-user-config",
            "-display",
            "none",
            "-serial",
            "stdio",
            "-monitor",
            "none",
            "-nic",
            "none",  # no network device at all: the guest has only lo and vcan0
            "-no-reboot",
            "-kernel",
            str(vmlinuz),
            "-initrd",
            str(initrd),
            "-append",
            cmdline,
            "-virtfs",
            "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap",
            "-virtfs",
            f"local,path={results},mount_tag=results,security_model=none",
        ]
        log(f"booting kernel {version} under qemu (software emulation, timeout {timeout:.0f} s)")
        boot_started = time.monotonic()
        tail: deque[str] = deque(maxlen=80)
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        reader = threading.Thread(target=_stream, args=(proc.stdout, tail, echo), daemon=True)
        reader.start()
        overran = False
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            overran = True
            log(f"the guest overran {timeout:.0f} s: killing qemu (pid {proc.pid})")
            proc.kill()
            proc.wait()
        except KeyboardInterrupt:
            log(f"interrupted: killing qemu (pid {proc.pid})")
            proc.kill()
            proc.wait()
            raise
        finally:
            reader.join(timeout=5)
        boot_seconds = time.monotonic() - boot_started
        note = f"install {install_seconds:.0f} s, qemu start to power-off {boot_seconds:.1f} s"
        with contextlib.suppress(OSError, ValueError):
            job_start, job_end = (float(x) for x in (results / "uptime").read_text().split())
            note += f", of which boot {job_start:.1f} s and tests {job_end - job_start:.1f} s"
        note += f"; qemu exit code {proc.returncode}"
        if overran:
            note = f"timed out after {timeout:.0f} s; {note}"
        code, counts, verdict = judge(results, overran=overran)
        if code != 0:
            if not echo:
                print("\n".join(tail), flush=True)
            log(f"{verdict}; {note}")
        return RunResult(code, counts, time.monotonic() - started, "guest", f"{verdict}; {note}")


def judge(results: Path, overran: bool = False) -> tuple[int, Counts, str]:
    """The guest's verdict from its results share: (exit code, counts, what happened).

    qemu exits 0 even when the guest panics or never ran the tests, so only the guest's own
    exit-code file counts, and only with at least one passed test: anything else is a failure.
    """
    counts = read_junit(results / "junit.xml") or Counts()
    failed = Counts(counts.passed, max(counts.failed, 1), counts.skipped)
    rc_file = results / "rc"
    if overran:
        return 1, failed, "the guest overran its time bound and was killed"
    if (results / "guest-error").exists():
        return 1, failed, f"the guest failed: {(results / 'guest-error').read_text().strip()}"
    if not rc_file.exists():
        return 1, failed, "the guest wrote no result (the tests did not run)"
    try:
        code = int(rc_file.read_text().strip())
    except ValueError:
        return 1, failed, f"the guest's exit-code file is unreadable: {rc_file.read_text()[:80]!r}"
    if code == 5:
        return 1, failed, "pytest collected no vcan tests"
    if code == 0 and counts.passed == 0:
        return 1, failed, f"pytest exited 0 but no test passed ({counts.line()})"
    if code != 0:
        return code, counts if counts.failed else failed, f"the guest's pytest exited {code}"
    return 0, counts, "passed"


def run_on_host(
    python: Path,
    env: Mapping[str, str],
    pytest_args: Sequence[str] = (),
    interface: str = DEFAULT_INTERFACE,
    paths: Sequence[str] = (SUITE,),
) -> RunResult:
    """Run the suite directly on a host that has SocketCAN and the interface up."""
    started = time.monotonic()
    missing = missing_can_utils()
    if missing:
        note = f"{' and '.join(missing)} missing on this host (Debian package can-utils): the suite needs them"
        return RunResult(1, Counts(failed=1), time.monotonic() - started, "host", note)
    with tempfile.TemporaryDirectory(prefix="blindgrasp-vcan-") as tmp:
        junit = str(Path(tmp) / "junit.xml")
        run_env = dict(env, BLINDGRASP_VCAN_INTERFACE=interface, BLINDGRASP_VCAN_REQUIRED="1")
        cmd = pytest_command(python, junit, pytest_args, paths)
        code = subprocess.run(cmd, env=run_env, cwd=ROOT, check=False).returncode
        counts = read_junit(Path(junit))
    if counts is None:
        return RunResult(1, Counts(failed=1), time.monotonic() - started, "host", "pytest wrote no report")
    if code == 5 or (code == 0 and counts.passed == 0):
        return RunResult(1, counts + Counts(failed=1), time.monotonic() - started, "host", "no vcan test ran")
    return RunResult(code, counts, time.monotonic() - started, "host", f"on {interface}")
