"""Child processes of a node graph: isolated DDS domains, log prefixing, guaranteed reaping.

Used by the launcher (``nbvs launch``), the session commands and the tests.  ROS-free: it only
sets the environment that rclpy reads (``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE``).
"""

from __future__ import annotations

import ctypes
import fcntl
import functools
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, MutableMapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from .waiting import wait_until

#: Domain ids handed out by ``allocate_domain_id``; 0 (the ROS default) is never used, so a
#: test graph never talks to a real rig left on the default domain.
DOMAIN_RANGE = range(101, 232)
_LOCK_DIR = Path(tempfile.gettempdir()) / "nbvs-domains"


class DomainLease:
    """An exclusive claim on a DDS domain id on this machine (an flock on a file).

    Held for the lifetime of the object (or until ``release``); other processes calling
    ``allocate_domain_id`` skip it, so parallel test runs never share a domain.
    """

    def __init__(self, domain_id: int, handle: IO[str]) -> None:
        self.domain_id = domain_id
        self._handle: IO[str] | None = handle

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def allocate_domain_id(start: int | None = None) -> DomainLease:
    """Claim a free domain id in ``DOMAIN_RANGE`` (starting near a pid-derived offset).

    The claim is an exclusive ``flock``, so concurrent processes (parallel test workers,
    two ``nbvs demo``) never get the same id.  The id in this process's own
    ``ROS_DOMAIN_ID``, if any, is never handed out either: every process started from this
    environment carries it (a rig's graph, the other test workers), and a test's orphan
    check would count, and kill, them as processes of its domain.
    """
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    n = len(DOMAIN_RANGE)
    first = (os.getpid() * 7 if start is None else start) % n
    inherited = os.environ.get("ROS_DOMAIN_ID", "").strip()
    for k in range(n):
        dom = DOMAIN_RANGE[(first + k) % n]
        if inherited == str(dom):
            continue
        handle = open(_LOCK_DIR / f"{dom}.lock", "w")  # noqa: SIM115 - held by the lease
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return DomainLease(dom, handle)
    raise RuntimeError(
        f"all DDS domain ids {DOMAIN_RANGE.start}-{DOMAIN_RANGE.stop - 1} are in use on this "
        "machine; stop other nbvs graphs or test runs and retry"
    )


#: The discovery range every process of the project defaults to: this host only.  A user
#: who sets ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (e.g. ``SUBNET`` for a rig spread over several
#: machines, with ``ROS_STATIC_PEERS`` as needed) is respected.
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"
DISCOVERY_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
#: Set in every child's environment: the pid of the process that started it (the launcher),
#: so ``die_with_parent`` can tell that it was orphaned before it asked the kernel.
PARENT_PID_VAR = "NBVS_PARENT_PID"


def default_discovery(env: dict[str, str] | None = None) -> str:
    """Default ``env`` (``os.environ`` when None) to localhost discovery; the range in force.

    An explicit, non-empty ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is kept as it is.  Call it
    before ``rclpy.init`` (rcl reads the variable there).
    """
    target: MutableMapping[str, str] = os.environ if env is None else env
    if not target.get(DISCOVERY_VAR):
        target[DISCOVERY_VAR] = DEFAULT_DISCOVERY_RANGE
    return target[DISCOVERY_VAR]


def ros_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a graph process: own domain, discovery on this host unless set."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    default_discovery(env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


#: Run by :func:`with_default_sigint` as ``python -I -S -c _RESET_SIGINT EXE ARGV0 ARGS...``:
#: SIGINT back to SIG_DFL, then ``execv`` in place (same pid, no site, builtins only).
_RESET_SIGINT = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    "os.execv(sys.argv[1], sys.argv[2:])"
)


def _all_exited(children: Sequence[Any]) -> bool:
    """Whether every child (a ``returncode`` holder) has exited."""
    return all(c.returncode is not None for c in children)


def sigint_ignored() -> bool:
    """Whether this process ignores SIGINT at the kernel level (``SigIgn`` in /proc).

    True when it was started with SIGINT ignored (a shell's background job, ``nohup``) and
    nothing installed a handler since; Python's view (``signal.getsignal``) where /proc is
    not there.  A handler installed by C code (rclpy's) counts as not ignored, as the kernel
    sees it: such a disposition is reset to the default across ``exec`` anyway.
    """
    try:
        status = Path("/proc/self/status").read_text()
    except OSError:
        return signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    for line in status.splitlines():
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    return signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def with_default_sigint(argv: Sequence[str], env: dict[str, str] | None = None) -> list[str]:
    """``argv`` made to start with SIGINT at its default disposition (for ``Popen``).

    An ignored signal stays ignored across ``fork`` and ``exec``, so a child of a process
    that ignores SIGINT would ignore the SIGINT it is told to stop with.  When this process
    ignores SIGINT, the command is prefixed by a tiny exec wrapper (this Python in isolated
    mode, no site: a few ms) that resets SIGINT to SIG_DFL and ``execv``-s the program in
    place, so the pid, the command line seen in /proc and the environment are the child's
    own; otherwise ``argv`` is returned unchanged (a handled or default SIGINT is SIG_DFL in
    the child already).  No ``preexec_fn``: Python code between fork and exec can deadlock
    in a process with threads (pump threads, executors).  A program not found on ``PATH``
    (``env``'s when given) is left unwrapped, so ``Popen`` reports it as usual.
    """
    args = list(argv)
    if not args or not sigint_ignored():
        return args
    exe = shutil.which(args[0], path=(env or os.environ).get("PATH"))
    if exe is None:
        return args
    return [sys.executable, "-I", "-S", "-c", _RESET_SIGINT, os.path.abspath(exe), *args]


@dataclass
class Child:
    """One started process and the thread that copies its output with a prefix."""

    name: str
    popen: subprocess.Popen[bytes]
    pump: threading.Thread | None = None
    lines: list[str] = field(default_factory=list)

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()


#: The signal on which a node writes every thread's stack to stderr (``nodes.runner``), sent
#: by ``ProcessGroup.stop(dump_signal=...)`` to a child that would otherwise be SIGKILLed.
DUMP_STACKS_SIGNAL = signal.SIGUSR1


class ProcessGroup:
    """Start named processes, prefix their output, and always reap them.

    Each child runs in its own session (process group), so ``stop`` can signal a node and
    everything it spawned.  ``stop`` sends SIGINT (rclpy shuts down cleanly), then SIGTERM,
    then SIGKILL after ``grace_s``; it is idempotent and also runs from ``__exit__``.

    Every child starts with SIGINT at its default disposition (:func:`with_default_sigint`),
    even when this process ignores it (``nbvs launch`` or ``nbvs demo`` run as a background
    job or under ``nohup``): SIGINT is how ``stop`` asks a child to stop cleanly, and a child
    in its own session gets no terminal's Ctrl-C, only that request.  Nodes install their own
    SIGINT handler anyway (``nodes.runner.run_node``); a private ``nbvs sim-daq`` keeps an
    inherited SIG_IGN (``interrupt_on_termination``) and, without this, would cost every
    ``stop`` its SIGINT grace period before the SIGTERM.
    """

    def __init__(
        self,
        env: dict[str, str] | None = None,
        sink: Callable[[str], None] | None = None,
        keep_lines: int = 2000,
    ) -> None:
        self.env = env
        self.children: list[Child] = []
        self._sink = sink
        self._keep = keep_lines

    def start(
        self,
        name: str,
        argv: Sequence[str],
        env: dict[str, str] | None = None,
        cwd: str | Path | None = None,
    ) -> Child:
        """Start ``argv`` as child ``name`` in its own session, output pumped to the sink.

        Call it from a thread that lives as long as the child (the main thread): a node's
        parent-death signal (``die_with_parent``) fires when the *thread* that forked it ends.
        """
        child_env = dict(env or self.env or os.environ)
        child_env[PARENT_PID_VAR] = str(os.getpid())
        popen = subprocess.Popen(
            with_default_sigint(argv, child_env),
            env=child_env,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        child = Child(name, popen)
        child.pump = threading.Thread(
            target=self._pump, args=(child,), daemon=True, name=f"pump-{name}"
        )
        child.pump.start()
        self.children.append(child)
        return child

    def _pump(self, child: Child) -> None:
        assert child.popen.stdout is not None
        for raw in iter(child.popen.stdout.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            child.lines.append(line)
            if len(child.lines) > self._keep:
                del child.lines[: len(child.lines) - self._keep]
            if self._sink is not None:
                self._sink(f"[{child.name}] {line}")
        child.popen.stdout.close()

    def _note(self, child: Child, text: str) -> None:
        """A line of the group's own about ``child``, where the child's output goes."""
        child.lines.append(text)
        if self._sink is not None:
            self._sink(f"[{child.name}] {text}")

    def first_dead(self) -> Child | None:
        """The first child that has exited, or None while all run."""
        return next((c for c in self.children if c.returncode is not None), None)

    def stop(self, grace_s: float = 15.0, dump_signal: int | None = None) -> dict[str, int]:
        """Stop every child (SIGINT, SIGTERM, SIGKILL) and return their exit codes.

        ``grace_s`` per step is generous: a driver stopping mid-run ramps its output down first.
        ``dump_signal``: sent to each child still alive before the SIGKILL, 1 s ahead, for
        children that dump their threads' stacks on it (the nodes: SIGUSR1, see
        ``nodes.runner.run_node``), so a hang leaves its cause in the child's output.
        """
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [c for c in self.children if c.returncode is None]
            if not alive:
                break
            if sig == signal.SIGKILL and dump_signal is not None:
                for c in alive:
                    self._note(
                        c,
                        f"did not stop within {2 * grace_s:g} s of SIGINT and SIGTERM: "
                        "its threads' stacks follow, then SIGKILL",
                    )
                    try:
                        os.kill(c.popen.pid, dump_signal)
                    except ProcessLookupError:
                        pass
                time.sleep(1.0)  # the dump is written from the signal handler; let it be pumped
            for c in alive:
                try:
                    os.killpg(c.popen.pid, sig)
                except ProcessLookupError:
                    pass
            try:  # escalate to the next signal when the grace period passes
                wait_until(
                    functools.partial(_all_exited, alive),
                    grace_s if sig != signal.SIGKILL else 10.0,
                    "",
                    poll_s=0.05,
                )
            except TimeoutError:
                pass
        codes = {}
        for c in self.children:
            c.popen.wait()
            # The group may hold grandchildren (e.g. the wheels' re-exec): make sure.
            try:
                os.killpg(c.popen.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            if c.pump is not None:
                c.pump.join(timeout=2.0)
            codes[c.name] = c.popen.returncode
        return codes

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def die_with_parent() -> None:
    """Ask the kernel to SIGTERM this process when its parent dies (Linux prctl).

    Called by every node first thing (before ``rclpy.init``): the launcher starts nodes
    in their own sessions (so stop() can signal each group), so a launcher killed without
    its clean-up would otherwise leave them running.  The setting survives the ROS wheels'
    bootstrap re-exec (``execve`` keeps the pid and the parent-death signal).  A launcher
    that died before the request is caught by comparing the parent with the pid it left in
    ``NBVS_PARENT_PID`` (without it, e.g. under ``ros2 run``, with the parent at entry).
    """
    expected = os.environ.get(PARENT_PID_VAR, "")
    parent = int(expected) if expected.isdigit() else os.getppid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the request: go now
        os.kill(os.getpid(), signal.SIGTERM)


#: The termination signal :func:`interrupt_on_termination`'s handler took (at most one).
_FIRED: list[int] = []


def check_interrupt() -> None:
    """Raise the KeyboardInterrupt of a termination signal that was lost.

    Python runs a signal handler between bytecodes of the main thread; when that happens
    inside a weakref callback or a ``__del__`` (garbage collection during a long step such
    as drawing a report), the KeyboardInterrupt it raises is only printed ("Exception
    ignored in ...") and the program carries on.  The handler records the signal first, so
    a command calls this at its next safe point and still ends as interrupted.
    """
    if _FIRED:
        raise KeyboardInterrupt(f"signal {_FIRED[0]}")


def interrupt_on_termination() -> None:
    """Turn SIGINT, SIGTERM and SIGHUP into one KeyboardInterrupt, so ``finally`` blocks run.

    The handler never blocks (it takes no lock): the first signal raises KeyboardInterrupt in
    the main thread; later ones are ignored, so a second Ctrl-C cannot cut the clean-up
    (stopping the graph, closing the bag) short.  Children die with the process anyway.

    A SIGINT (or SIGHUP) that the process was started with ignored stays ignored: whoever
    started it (``nohup``, a shell's background job) asked for that, and SIGTERM still
    stops it.  Its own children do not inherit that: :class:`ProcessGroup` starts them with
    SIGINT at the default (:func:`with_default_sigint`), since SIGINT is how it stops them.
    A test that plays a user pressing Ctrl-C starts the command the same way.
    """
    _FIRED.clear()

    def handler(signum: int, _frame: object) -> None:
        if _FIRED:
            return
        _FIRED.append(signum)
        raise KeyboardInterrupt(f"signal {signum}")

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if sig != signal.SIGTERM and signal.getsignal(sig) is signal.SIG_IGN:
            continue  # started with it ignored (nohup, a shell's background job): keep that
        signal.signal(sig, handler)
    _quiet_swallowed_interrupts()


def _quiet_swallowed_interrupts() -> None:
    """The KeyboardInterrupt our handler raises inside a ``__del__`` or GC callback cannot
    propagate: Python would print it as "Exception ignored ... Traceback" (seen in
    ``nbvs demo`` on Ctrl-C during the report).  It is not lost (:func:`check_interrupt`
    re-raises it at the next safe point), so that one is not printed; every other
    unraisable exception still goes to the previous hook."""
    previous = sys.unraisablehook
    if getattr(previous, "_nbvs_quiet", False):
        return

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _FIRED:
            return
        previous(unraisable)

    hook._nbvs_quiet = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook
