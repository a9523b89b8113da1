"""Crafted session bags whose ids are paths: `nbvs report` / `nbvs analyze` write nothing
outside reports/ (real bags written with the project's BagWriter, the real CLI in this
process via ``cli.main``, the filesystem as the truth)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.session_bag import write_session_bag
from tests.helpers.session_fixtures import run_nbvs

pytestmark = [pytest.mark.fault]
EVIL = "../../../tmp/evil"


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def nbvs(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return run_nbvs(list(args), cwd)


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
    from nbvs_ros.core.physics.synthetic import synthetic_record

    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    force, h = synthetic_record(duration_s=0.5, seed=1)
    fs = 50e3
    t = np.arange(force.size) / fs
    csv = cwd / "...csv"  # Path('...csv').stem == '..': reports/.. is the working directory
    rows = "\n".join(f"{a:.9g},{b:.9g},{c:.9g}" for a, b, c in zip(t, force, h, strict=True))
    csv.write_text("time_s,force_N,indentation_m\n" + rows + "\n")
    out = nbvs(cwd, "analyze", str(csv), "--order", "2")
    assert "Traceback" not in out.stderr, out.stderr
    # Either refused (the folder would leave reports/) or written to a folder that is named
    # after the stem plus a hash of the path: inside reports/ in both cases.
    assert out.returncode in (0, 2), out.stdout[-2000:] + out.stderr[-2000:]
    assert not (cwd / "report.html").exists()
    written = [p.resolve() for p in cwd.rglob("report.html")]
    assert all((cwd / "reports").resolve() in p.parents for p in written), written
    if out.returncode == 2:
        assert "leaves" in out.stderr, out.stderr
    else:
        assert written, out.stdout
