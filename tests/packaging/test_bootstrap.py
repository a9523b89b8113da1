"""scripts/bootstrap.py: broken environments fail with a message naming the piece and the fix."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from tests.conftest import REPO

BOOTSTRAP = REPO / "scripts" / "bootstrap.py"
HOST_PY = getattr(sys, "_base_executable", None) or shutil.which("python3")


def run_bootstrap(*args: str, env: dict[str, str] | None = None):
    return subprocess.run(
        [HOST_PY, str(BOOTSTRAP), *args],
        env=env or dict(os.environ),
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_missing_cmake_is_named(tmp_path: Path) -> None:
    # A PATH with python but without cmake/make/gcc.
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "python3").symlink_to(Path(HOST_PY).resolve())
    proc = run_bootstrap(env={"PATH": str(bindir), "HOME": str(tmp_path)})
    assert proc.returncode == 1
    assert "cmake" in proc.stderr and "apt-get install" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_version_mismatch_is_named(tmp_path: Path) -> None:
    lock = tmp_path / "bad.lock"
    lock.write_text("numpy==0.0.1\nscipy==1.17.1\n")
    proc = run_bootstrap("--check", "--venv", sys.prefix, "--lock", str(lock))
    assert proc.returncode == 1
    assert "numpy" in proc.stderr and "0.0.1" in proc.stderr and "fix:" in proc.stderr
    assert "scipy" not in proc.stderr.split("fix:")[0]  # the matching pin is not blamed


def test_failed_wheel_download_is_named(tmp_path: Path) -> None:
    lock = tmp_path / "missing.lock"
    lock.write_text("nbvs-no-such-package-anywhere==9.9.9\n")
    venv = tmp_path / "venv"
    proc = run_bootstrap("--venv", str(venv), "--lock", str(lock))
    assert proc.returncode == 1
    assert "pinned wheels" in proc.stderr and "nbvs-no-such-package-anywhere" in proc.stderr
    assert "PyPI" in proc.stderr and "Traceback" not in proc.stderr


def test_second_run_does_no_work() -> None:
    first = run_bootstrap()
    assert first.returncode == 0, first.stderr
    t0 = time.monotonic()
    again = run_bootstrap()
    elapsed = time.monotonic() - t0
    assert again.returncode == 0, again.stderr
    assert "installing" not in again.stdout and "building" not in again.stdout
    assert elapsed < 10.0  # generous: a no-op run measures ~0.3 s
