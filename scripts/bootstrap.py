#!/usr/bin/env python3
"""Bring the project environment up to date, idempotently, with the standard library only.

Steps, each skipped when its stamp says nothing changed:

1. check the host tools (Python 3.11, cmake, a C/C++ compiler, make);
2. create ``.venv`` and install the pinned wheels of ``requirements.lock``;
3. repair the ROS wheels' exported cmake files, which hard-code their build host's
   Python and numpy include directories, to this venv's real paths;
4. build the ``nbvs_msgs`` interfaces with cmake against the wheels and install them
   into ``.venv`` (no environment variables needed afterwards);
5. install ``nbvs_ros`` itself in editable mode (console scripts in ``.venv/bin``).

Every failure prints one ``bootstrap: error:`` paragraph naming the missing piece and the fix,
and exits with status 1.  Run ``scripts/bootstrap.py --force`` to redo every step.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv"
LOCK = ROOT / "requirements.lock"
VPY = VENV / "bin" / "python"
STAMPS = VENV / ".nbvs-stamps"
GRAPH_PY = ROOT / "nbvs_ros" / "graph.py"
#: nbvs_msgs's cmake build tree; tests/packaging/test_colcon.py reuses it as colcon's
#: ``<build base>/nbvs_msgs`` (reconfigured for its workspace: the next build here
#: reconfigures it for the venv first, as ensure_interfaces always does).
BUILD = VENV / ".nbvs-build" / "nbvs_msgs"


def set_paths(venv: Path, lock: Path) -> None:
    """Point the steps at another venv / lock file (used by the tests of this script)."""
    global VENV, LOCK, VPY, STAMPS, BUILD
    VENV, LOCK = venv.resolve(), lock.resolve()
    VPY = VENV / "bin" / "python"
    STAMPS = VENV / ".nbvs-stamps"
    BUILD = VENV / ".nbvs-build" / "nbvs_msgs"


MSG_PKG = ROOT / "msg_schemas" / "nbvs_msgs"
PY_TAG = (3, 11)
# The wheels were built on a manylinux host; these paths are baked into their cmake exports.
HOST_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
HOST_NP_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


class BootstrapError(RuntimeError):
    """A step failed; the message names the problem and the fix."""


#: When this run started: each line says how far in it is (where a slow first run spends).
_T0 = time.monotonic()


def log(msg: str) -> None:
    print(f"bootstrap: [{time.monotonic() - _T0:5.1f} s] {msg}", flush=True)


def run(
    cmd: list[str], what: str, fix: str, cwd: Path | None = None, env: dict[str, str] | None = None
) -> str:
    """Run a command; on failure raise BootstrapError with its last output lines."""
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    if proc.returncode != 0:
        tail = "\n".join("    " + line for line in proc.stdout.strip().splitlines()[-15:])
        raise BootstrapError(f"{what} failed (exit {proc.returncode}).\n{tail}\n  fix: {fix}")
    return proc.stdout


def digest(*paths: Path, extra: str = "") -> str:
    """sha256 over file contents (directories recursively, sorted) and an extra string."""
    h = hashlib.sha256(extra.encode())
    for p in paths:
        files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(ROOT) if f.is_relative_to(ROOT) else f).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def stamp_ok(name: str, value: str) -> bool:
    f = STAMPS / name
    return f.is_file() and f.read_text() == value


def write_stamp(name: str, value: str) -> None:
    STAMPS.mkdir(parents=True, exist_ok=True)
    (STAMPS / name).write_text(value)


def check_host_tools() -> None:
    if sys.version_info[:2] != PY_TAG:
        raise BootstrapError(
            f"Python {PY_TAG[0]}.{PY_TAG[1]} is required (the ROS 2 Jazzy wheels are cp311), "
            f"this is {sys.version.split()[0]} at {sys.executable}.\n"
            "  fix: run this script with python3.11, e.g. `python3.11 scripts/bootstrap.py`."
        )
    missing = []
    for tool, pkg in (("cmake", "cmake"), ("make", "make"), ("gcc", "gcc"), ("g++", "g++")):
        if shutil.which(tool) is None:
            missing.append((tool, pkg))
    if missing:
        names = ", ".join(t for t, _ in missing)
        pkgs = " ".join(p for _, p in missing)
        raise BootstrapError(
            f"{names} not found on PATH; they build the nbvs_msgs interfaces.\n"
            f"  fix: `apt-get install {pkgs}` (cmake >= 3.16), then rerun."
        )
    out = subprocess.run(["cmake", "--version"], stdout=subprocess.PIPE, text=True).stdout
    m = re.search(r"(\d+)\.(\d+)", out)
    if m and (int(m[1]), int(m[2])) < (3, 16):
        raise BootstrapError(
            f"cmake {m[0]} is too old; nbvs_msgs needs >= 3.16.\n"
            "  fix: install a newer cmake (`pip install cmake` or apt)."
        )


def ensure_venv() -> None:
    if VPY.exists():
        ver = subprocess.run(
            [str(VPY), "-c", "import sys; print(sys.version_info[:2])"],
            stdout=subprocess.PIPE,
            text=True,
        ).stdout.strip()
        if ver != str(PY_TAG):
            raise BootstrapError(
                f".venv uses Python {ver}, the wheels need {PY_TAG}.\n"
                "  fix: `rm -rf .venv` and rerun with python3.11."
            )
        return
    log("creating .venv")
    run(
        [sys.executable, "-m", "venv", str(VENV)],
        "creating the virtual environment",
        "install the venv module (`apt-get install python3-venv`) and rerun.",
    )


def pinned_versions() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, ver = line.split("==", 1)
            pins[re.sub(r"\[.*\]", "", name).strip().lower().replace("_", "-")] = ver.strip()
    return pins


def check_installed_versions() -> None:
    """Compare installed distributions with the lock; a mismatch names package and fix."""
    code = (
        "import importlib.metadata as m, json, sys\n"
        "out = {}\n"
        "for d in m.distributions():\n"
        "    out[d.metadata['Name'].lower().replace('_', '-')] = d.version\n"
        "print(json.dumps(out))\n"
    )

    out = run(
        [str(VPY), "-c", code],
        "listing installed packages",
        "`rm -rf .venv` and rerun scripts/bootstrap.py.",
        env={**os.environ, "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1"},
    )
    have = json.loads(out.strip().splitlines()[-1])
    bad = []
    for name, ver in pinned_versions().items():
        if name not in have:
            bad.append(f"{name} is missing (want {ver})")
        elif have[name] != ver:
            bad.append(f"{name} {have[name]} is installed, requirements.lock pins {ver}")
    if bad:
        raise BootstrapError(
            "the environment does not match requirements.lock: "
            + "; ".join(bad[:5])
            + ("; ..." if len(bad) > 5 else "")
            + "\n  fix: rerun `scripts/bootstrap.py --force` (reinstalls the pins), "
            "or `rm -rf .venv` and rerun."
        )


#: Packages once pinned in requirements.lock and dropped since: ``pip install -r`` never
#: removes anything, so an existing .venv would keep them.  pytest-rerunfailures: the suite
#: reruns no failed test (a flaky test is a bug to fix at its cause).
RETIRED = ("pytest-rerunfailures",)


def remove_retired() -> None:
    """Uninstall the ``RETIRED`` packages still in .venv (a no-op in a fresh one)."""
    run(
        [str(VPY), "-m", "pip", "uninstall", "--disable-pip-version-check", "-q", "-y", *RETIRED],
        "removing packages no longer in requirements.lock",
        "`rm -rf .venv` and rerun scripts/bootstrap.py.",
    )


def ensure_wheels(force: bool) -> None:
    key = digest(LOCK)
    if not force and stamp_ok("wheels", key):
        check_installed_versions()  # ~0.1 s: catches a hand-upgraded or removed package
        return
    log("installing pinned wheels from requirements.lock (first run: ~1 min)")
    # --no-compile: Python compiles what is imported, on first import (pip's byte-compiling
    # of every module of every wheel took 28 s of the 85 s install, most of it never run).
    run(
        [
            str(VPY),
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "--no-compile",
            "-q",
            "-r",
            str(LOCK),
        ],
        "downloading/installing the pinned wheels (pip install -r requirements.lock)",
        "check that PyPI is reachable (pip config, proxy), that the pinned versions exist "
        "for Python 3.11 on this platform, then rerun scripts/bootstrap.py.",
    )
    remove_retired()
    check_installed_versions()
    write_stamp("wheels", key)


def repair_cmake_exports() -> int:
    """Point the wheels' exported cmake files at this venv's Python and numpy headers."""
    code = (
        "import sysconfig, numpy; print(sysconfig.get_paths()['include']); "
        "print(numpy.get_include())"
    )
    out = run(
        [str(VPY), "-c", code],
        "locating the venv's Python and numpy include dirs",
        "rerun `scripts/bootstrap.py --force` (numpy may be missing).",
        env={**os.environ, "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1"},
    )
    py_inc, np_inc = out.strip().splitlines()[-2:]
    for inc, what in ((py_inc, "Python.h"), (np_inc, "numpy/arrayobject.h")):
        if not (Path(inc) / what.split("/")[-1]).exists() and not (Path(inc) / what).exists():
            raise BootstrapError(
                f"{what} not found under {inc}; the interface build needs it.\n"
                "  fix: install the Python development headers "
                "(`apt-get install python3.11-dev`) and rerun."
            )
    fixed = 0
    for f in (VENV / "share").rglob("*.cmake"):
        text = f.read_text(errors="surrogateescape")
        if HOST_PY_INCLUDE not in text and HOST_NP_INCLUDE not in text:
            continue
        text = text.replace(HOST_NP_INCLUDE, np_inc).replace(HOST_PY_INCLUDE, py_inc)
        f.write_text(text, errors="surrogateescape")
        fixed += 1
    return fixed


def ensure_interfaces(force: bool) -> None:
    key = digest(MSG_PKG, LOCK)
    if not force and stamp_ok("nbvs_msgs", key):
        return
    fixed = repair_cmake_exports()
    log(f"repaired {fixed} exported cmake files; building nbvs_msgs (~1-2 min)")
    BUILD.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "CMAKE_PREFIX_PATH": str(VENV)}
    run(
        [
            "cmake",
            str(MSG_PKG),
            f"-DCMAKE_INSTALL_PREFIX={VENV}",
            f"-DPython3_EXECUTABLE={VPY}",
            "-DBUILD_TESTING=OFF",
            "-DCMAKE_BUILD_TYPE=Release",
            # rclpy loads the C type supports only: the C++ ones unoptimised (CMakeLists.txt)
            "-DNBVS_MSGS_UNOPTIMISED_CPP=ON",
        ],
        "configuring nbvs_msgs with cmake",
        "read the cmake output above; if a package is not found, rerun "
        "`scripts/bootstrap.py --force` to reinstall the interface build wheels.",
        cwd=BUILD,
        env=env,
    )
    run(
        ["make", f"-j{os.cpu_count() or 2}", "install"],
        "building nbvs_msgs (make install)",
        "read the compiler output above; `rm -rf .venv/.nbvs-build` and rerun.",
        cwd=BUILD,
        env=env,
    )
    run(
        [str(VPY), "-c", "import nbvs_msgs.msg, nbvs_msgs.srv, nbvs_msgs.action"],
        "importing the freshly built nbvs_msgs",
        "`rm -rf .venv/.nbvs-build` and rerun `scripts/bootstrap.py --force`.",
    )
    write_stamp("nbvs_msgs", key)


def ensure_project(force: bool) -> None:
    # graph.py holds the node registry setup.py makes the executables from: a new node
    # needs the reinstall too; package.xml holds the version the metadata carries
    key = digest(
        ROOT / "setup.py",
        ROOT / "setup.cfg",
        ROOT / "pyproject.toml",
        ROOT / "package.xml",
        LOCK,
        GRAPH_PY,
    )
    if not force and stamp_ok("nbvs_ros", key) and (VENV / "bin" / "nbvs").exists():
        return
    log("installing nbvs_ros (editable) and its executables into .venv/bin")
    run(
        [
            str(VPY),
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-e",
            str(ROOT),
        ],
        "installing nbvs_ros in editable mode",
        "read the pip output above; rerun `scripts/bootstrap.py --force`.",
    )
    write_stamp("nbvs_ros", key)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="redo every step")
    ap.add_argument(
        "--check",
        action="store_true",
        help="only verify host tools and installed versions; change nothing",
    )
    ap.add_argument("--venv", type=Path, default=VENV, help="environment (default .venv)")
    ap.add_argument("--lock", type=Path, default=LOCK, help="pins (default requirements.lock)")
    args = ap.parse_args(argv)
    set_paths(args.venv, args.lock)
    t0 = time.monotonic()
    try:
        if not LOCK.is_file():
            raise BootstrapError(
                f"{LOCK} does not exist.\n  fix: run from a complete checkout, or pass --lock FILE."
            )
        check_host_tools()
        if args.check:
            if not VPY.exists():
                raise BootstrapError(
                    f"no environment at {VENV}.\n  fix: run scripts/bootstrap.py to create it."
                )
            check_installed_versions()
            return 0
        ensure_venv()
        ensure_wheels(args.force)
        ensure_interfaces(args.force)
        ensure_project(args.force)
    except BootstrapError as exc:
        print(f"bootstrap: error: {exc}", file=sys.stderr)
        return 1
    dt = time.monotonic() - t0
    if dt > 1.0:
        log(f"environment ready in {dt:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
