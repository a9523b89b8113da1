"""Start the simulated NI-DAQmx device for tests (a real gRPC server in its own process).

TEMPORARY: runs the research fake (``_fake_daqmx_server.py``) until ``nbvs sim-daq`` lands;
the lead swaps the command line here at merge.  The server logs every RPC to ``log``.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

SERVER = Path(__file__).resolve().parent / "_fake_daqmx_server.py"


@dataclass
class FakeDaq:
    popen: subprocess.Popen
    address: str
    log: Path

    def rpcs(self, name: str) -> int:
        """How many ``name`` RPCs the server received so far."""
        text = self.log.read_text() if self.log.exists() else ""
        return sum(1 for line in text.splitlines() if f" RPC {name} " in line)

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
        self.popen.wait(timeout=10)


def start_fake_daq(workdir: Path, latency_samples: int = 0) -> FakeDaq:
    log = Path(workdir) / "daq_rpc.log"
    popen = subprocess.Popen(
        [sys.executable, str(SERVER), "--port", "0", "--log", str(log)]
        + ["--latency-samples", str(latency_samples)],
        stdout=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    assert popen.stdout is not None
    line = popen.stdout.readline()
    if "listening on" not in line:
        popen.kill()
        raise RuntimeError(f"simulated DAQ did not start: {line!r}")
    return FakeDaq(popen, line.strip().rsplit(" ", 1)[1], log)
