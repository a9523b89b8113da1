"""Crafted session bags whose ids are paths: `nbvs report` / `nbvs analyze` write nothing
outside reports/ (real bags written with the project's BagWriter, the real CLI in a
subprocess, the filesystem as the truth)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.fault]
NBVS = str(Path(sys.executable).parent / "nbvs")
EVIL = "../../../tmp/evil"


def write_session_bag(bag_dir: Path, session_id: str) -> None:
    """A complete, analysable session bag (synthetic Lee-Radok runs) for ``session_id``."""
    from nbvs_msgs.msg import IterationReport, RigParameters, Waveform
    from std_msgs.msg import String

    from nbvs_ros.bag import BagWriter, serialize
    from nbvs_ros.core.synthetic import synthetic_record
    from nbvs_ros.graph import BLOCK_QOS, EVENT_QOS, LATCHED_QOS, Topics
    from nbvs_ros.msgconv import make_block, to_float_array

    fs, k, c = 50e3, 0.065, 85e-9  # Hz, N/m, m/V
    force, h = synthetic_record(duration_s=0.5, seed=3)
    d_hard = force / k  # the cantilever deflection (m) on a rigid reference
    d_soft = d_hard - h  # Eq. 7: h = d_H - d_S
    u = np.linspace(0.0, 1.0, force.size)
    # the force measured on the soft run tracks the desired one to ~0.1 % (not exactly)
    measured = force + 0.5e-12 * np.random.default_rng(4).standard_normal(force.size)
    soft, hard = f"{session_id}-it01-soft", f"{session_id}-hard"
    t = 1_797_000_000_000_000_000
    with BagWriter(bag_dir) as w:
        w.add_topic(Topics.SESSION, "std_msgs/msg/String", [EVENT_QOS.profile()])
        w.add_topic(Topics.TRAJECTORY, "nbvs_msgs/msg/Waveform", [LATCHED_QOS.profile()])
        w.add_topic(Topics.RIG, "nbvs_msgs/msg/RigParameters", [LATCHED_QOS.profile()])
        w.add_topic(Topics.ITERATION, "nbvs_msgs/msg/IterationReport", [EVENT_QOS.profile()])
        for topic in (Topics.COMMAND, Topics.DEFLECTION, Topics.FORCE):
            w.add_topic(topic, "nbvs_msgs/msg/SignalBlock", [BLOCK_QOS.profile()])

        def put(topic: str, msg) -> None:
            nonlocal t
            t += 1000
            w.write(topic, serialize(msg), t)

        start = {"event": "start", "session_id": session_id, "options": {"order": 2}}
        put(Topics.SESSION, String(data=json.dumps(start)))
        wf = Waveform(waveform_id="traj-0001", kind="white_noise", unit="N")
        wf.sample_rate_hz, wf.cutoff_hz, wf.samples = fs, 4500.0, to_float_array(force)
        put(Topics.TRAJECTORY, wf)
        rig = RigParameters(session_id=session_id, spring_constant_n_per_m=k)
        rig.sensitivity_m_per_v, rig.tip_radius_m, rig.poisson_ratio = c, 57e-9, 0.5
        rig.sample_rate_hz, rig.cutoff_hz, rig.backend = fs, 4500.0, "sim"
        put(Topics.RIG, rig)
        for run_id, surface, defl in ((soft, "soft", d_soft), (hard, "hard", d_hard)):
            for topic, signal, unit, data in (
                (Topics.COMMAND, "command", "V", u),
                (Topics.DEFLECTION, "deflection", "m", defl),
                (Topics.FORCE, "force", "N", measured if surface == "soft" else defl * k),
            ):
                put(
                    topic,
                    make_block(
                        run_id,
                        signal,
                        unit,
                        data,
                        first_sample_index=0,
                        sample_rate_hz=fs,
                        block_index=0,
                        last=True,
                        record_length=data.size,
                        surface=surface,
                    ),
                )
        put(Topics.ITERATION, IterationReport(iteration=1, run_id=soft, e2_percent=1.0))
        summary = {"hard_run_id": hard, "miic": {"best_run_id": soft}, "requested_order": 2}
        end = {"event": "end", "session_id": session_id, "summary": summary}
        put(Topics.SESSION, String(data=json.dumps(end)))


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def nbvs(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([NBVS, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.fixture
def layout(tmp_path: Path) -> tuple[Path, Path]:
    """(cwd, bag): cwd three levels down, so reports/../../../tmp/evil stays in tmp_path."""
    cwd = tmp_path / "a" / "b" / "c"
    cwd.mkdir(parents=True)
    bag = tmp_path / "bags" / "crafted"
    write_session_bag(bag, EVIL)
    return cwd, bag


@pytest.mark.parametrize("command", ["report", "analyze"])
def test_a_bag_whose_session_id_is_a_path_is_refused(layout, tmp_path, command):
    cwd, bag = layout
    before = tree(tmp_path)
    out = nbvs(cwd, command, str(bag))
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    errors = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(errors) == 1 and errors[0].startswith("error: "), out.stderr
    assert EVIL in errors[0] and "session id" in errors[0], errors[0]
    assert "Traceback" not in out.stderr
    # Nothing was written anywhere: not at the target, not under reports/.
    assert tree(tmp_path) == before, sorted(tree(tmp_path) - before)
    assert not (tmp_path / "a" / "tmp").exists()


@pytest.mark.slow
def test_the_same_bag_with_a_safe_id_gives_a_report_under_reports(tmp_path):
    """Control: the crafted bag is complete; only its id made it be refused."""
    cwd = tmp_path / "work"
    cwd.mkdir()
    bag = tmp_path / "bags" / "crafted"
    write_session_bag(bag, "safe-1")
    out = nbvs(cwd, "report", str(bag))
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert (cwd / "reports" / "safe-1" / "report.html").is_file()
    assert tree(cwd) == {"reports", "reports/safe-1"} | {
        f"reports/safe-1/{p.name}" for p in (cwd / "reports" / "safe-1").iterdir()
    }


def test_a_csv_named_dotdot_cannot_put_its_report_outside_reports(tmp_path):
    from nbvs_ros.core.synthetic import synthetic_record

    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    force, h = synthetic_record(duration_s=0.5, seed=1)
    fs = 50e3
    t = np.arange(force.size) / fs
    csv = cwd / "...csv"  # Path('...csv').stem == '..': reports/.. is the working directory
    rows = "\n".join(f"{a:.9g},{b:.9g},{c:.9g}" for a, b, c in zip(t, force, h, strict=True))
    csv.write_text("time_s,force_N,indentation_m\n" + rows + "\n")
    out = nbvs(cwd, "analyze", str(csv), "--order", "2")
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    assert "leaves" in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert not (cwd / "report.html").exists()
