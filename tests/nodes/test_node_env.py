"""A node process runs one BLAS thread (``nbvs_ros/nodes/__init__.py``).

Truth: the kernel's task list (``/proc/self/task``) of a Python process that imported numpy
with and without the nodes package first.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _threads(code: str, env: dict[str, str]) -> int:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}; import os; print(len(os.listdir('/proc/self/task')))"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return int(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: OpenBLAS starts no pool")
def test_the_nodes_package_gives_numpy_one_blas_thread_unless_told_otherwise() -> None:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    plain = _threads("import numpy", env)
    assert plain > 1, "numpy alone started no BLAS pool: this test would prove nothing"
    assert _threads("import nbvs_ros.nodes, numpy", env) == 1
    # a value in the environment wins
    assert _threads("import nbvs_ros.nodes, numpy", {**env, "OPENBLAS_NUM_THREADS": "2"}) == 2
