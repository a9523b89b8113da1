"""``nbvs launch --sim`` as a real process in a test: its nodes by name, their logs, exit codes.

The launcher prints every node's output prefixed ``[<node>] `` and, when it stops, one line
``nbvs launch: stopped <node> (<exit status>), ...``; this class reads both back from the
launcher's output file.  The launcher runs in its own session (``killpg`` reaches it and
nothing else), with SIGINT at its default disposition: a test run started as a background
job of a shell inherits SIGINT *ignored*, Python keeps it ignored, and the Ctrl-C a test
sends would then do nothing.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from nbvs_ros.graph import LAUNCHED_NODES
from nbvs_ros.launch import default_config_dir
from nbvs_ros.procs import ros_env, with_default_sigint

NBVS = str(Path(sys.executable).parent / "nbvs")

#: Node parameters of a short, cheap session for the tests that assert no fit number (fault
#: and kill tests): 1 s trajectories at 3 kHz, band 1 kHz (below the 1.5 kHz Nyquist; the
#: estimator's band ends there too), the plant paced in real time so that a session still
#: runs for seconds after its first iteration (a kill or freeze lands mid-session).
SHORT_RUN_PARAMS: dict[str, dict[str, object]] = {
    "trajectory_server": {"duration_s": 1.0, "sample_rate_hz": 3000.0, "cutoff_hz": 1000.0},
    "sim_plant": {"sample_rate_hz": 3000.0, "realtime": True},
    "z_piezo_driver": {"sample_rate_hz": 3000.0},
    "compliance_estimator": {"cutoff_hz": 1000.0},
}


def short_run_config(dest: Path) -> Path:
    """A copy of the shipped ``config/`` at ``dest/config`` with :data:`SHORT_RUN_PARAMS`."""
    cdir = Path(dest) / "config"
    shutil.copytree(default_config_dir(), cdir)
    for node, values in SHORT_RUN_PARAMS.items():
        path = cdir / f"{node}.yaml"
        doc = yaml.safe_load(path.read_text())
        doc[node]["ros__parameters"].update(values)
        path.write_text(yaml.safe_dump(doc))
    return cdir


class Launched:
    """``nbvs launch --sim --domain-id <domain_id> [flags]`` started in ``cwd``.

    The nodes' working directory is ``cwd`` too: the recorder writes ``cwd/bags/<session>``.
    """

    def __init__(self, domain_id: int, cwd: Path, *flags: str) -> None:
        self.domain_id = domain_id
        self.out_path = Path(cwd) / "launch.out"
        self._out = self.out_path.open("wb")
        self.popen = subprocess.Popen(
            with_default_sigint([NBVS, "launch", "--sim", "--domain-id", str(domain_id), *flags]),
            cwd=cwd,
            env=ros_env(domain_id),
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def output(self) -> str:
        return self.out_path.read_text(errors="replace")

    def node_log(self, name: str) -> str:
        """Everything node ``name`` printed so far (its prefix removed)."""
        tag = f"[{name}] "
        return "\n".join(
            line[len(tag) :] for line in self.output().splitlines() if line.startswith(tag)
        )

    def node_pids(self, timeout_s: float = 120.0) -> dict[str, int]:
        """{node: pid} of every launched node (the launcher's children), waited for."""
        deadline = time.monotonic() + timeout_s
        found: dict[str, int] = {}
        while time.monotonic() < deadline:
            found = {}
            for pid, cmd in self._children().items():
                for name in LAUNCHED_NODES:
                    if f"/{name} " in cmd or cmd.endswith(f"/{name}"):
                        found[name] = pid
            if len(found) == len(LAUNCHED_NODES):
                return found
            if self.popen.poll() is not None:
                break
            time.sleep(0.2)
        raise AssertionError(
            f"nbvs launch started {sorted(found)} of {len(LAUNCHED_NODES)} nodes "
            f"(exit status {self.popen.poll()}):\n{self.output()[-3000:]}"
        )

    def _children(self) -> dict[int, str]:
        kids: dict[int, str] = {}
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                if int(stat[1]) != self.popen.pid or stat[0] == "Z":
                    continue
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except (OSError, IndexError, ValueError):
                continue
            kids[int(entry.name)] = cmd.rstrip()
        return kids

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match[str]:
        """The first match of ``pattern`` in the launcher's output; AssertionError on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            m = re.search(pattern, self.output())
            if m:
                return m
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"no {pattern!r} from nbvs launch within {timeout_s:g} s:\n"
                    f"{self.output()[-3000:]}"
                )
            time.sleep(0.1)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"nbvs launch still running after {timeout_s:g} s:\n{self.output()[-3000:]}"
            ) from None

    def stopped_codes(self) -> dict[str, int]:
        """{node: exit status} from the launcher's ``stopped`` line (after it exited)."""
        m = re.search(r"^nbvs launch: stopped (.*)$", self.output(), re.M)
        assert m, f"no 'stopped' line from nbvs launch:\n{self.output()[-3000:]}"
        return {name: int(code) for name, code in re.findall(r"(\w+) \((-?\d+)\)", m.group(1))}

    def interrupt(self) -> None:
        """Ctrl-C: SIGINT to the launcher only (it stops its nodes itself)."""
        os.kill(self.popen.pid, signal.SIGINT)

    def close(self) -> None:
        """Stop the launcher if it still runs (SIGINT, then SIGKILL of its session)."""
        if self.popen.poll() is None:
            self.interrupt()
            try:
                self.popen.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        self._out.close()
