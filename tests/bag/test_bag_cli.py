"""``nbvs bag info`` / ``nbvs bag recover`` on complete and half-written bags."""

from __future__ import annotations

from pathlib import Path

from nbvs_ros.commands import bag as bag_cmd

from . import write_sample_bag


def test_info_lists_sessions_runs_iterations_and_topics(tmp_path: Path, capsys) -> None:
    d = tmp_path / "b"
    write_sample_bag(d)
    assert bag_cmd.main(["info", str(d)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "(complete)" in out and "messages:   21" in out
    assert "sessions:   s-test" in out
    assert "s-test-it01-soft  [soft]  record 4000 samples" in out
    assert "force            4 blocks       5500 samples" in out
    assert "iterations (2):" in out and "converged" in out
    assert "/nbvs/force" in out and "nbvs_msgs/msg/SignalBlock" in out
    assert "missing:" not in out


def test_info_on_a_half_written_bag_says_what_is_missing(tmp_path: Path, capsys) -> None:
    d = tmp_path / "half"
    write_sample_bag(d, chunk_size_bytes=20_000)
    mcap = d / "half_0.mcap"
    with mcap.open("r+b") as f:
        f.truncate(int(mcap.stat().st_size * 0.6))
    assert bag_cmd.main(["info", str(d)]) == 0
    out, err = capsys.readouterr()
    assert err.startswith("warning: ") and "nbvs bag recover" in err
    assert "(INCOMPLETE)" in out and "DAMAGED" in out
    assert "missing:" in out and "footer and summary" in out
    assert "messages the writer accepted but that are not on disk" in out
    assert f"fix: run `nbvs bag recover {d}`" in out

    assert bag_cmd.main(["recover", str(d)]) == 0
    out, _ = capsys.readouterr()
    assert "rebuilt from the complete chunks" in out and "at least" in out
    assert bag_cmd.main(["info", str(d)]) == 0
    out, err = capsys.readouterr()
    assert "(complete)" in out and err == ""
