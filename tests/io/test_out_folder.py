"""The one output-folder check behind ``nbvs analyze --export-csv`` and ``nbvs batch --out``."""

from __future__ import annotations

from pathlib import Path

from nbvs_ros.io.out_folder import output_folder_problem

FILES = ("a.csv", "b.csv")


def test_a_new_folder_under_a_writable_one_is_fine(tmp_path: Path) -> None:
    assert output_folder_problem("--out", tmp_path / "x" / "y", FILES, False, "it") is None


def test_existing_result_files_need_force_and_other_files_do_not(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert output_folder_problem("--out", tmp_path, FILES, False, "it") is None
    (tmp_path / "b.csv").write_text("old")
    msg = output_folder_problem("--out", tmp_path, FILES, False, "it")
    assert msg == (
        f"--out {tmp_path} already holds b.csv: pass --force to overwrite them, or another folder"
    )
    assert output_folder_problem("--out", tmp_path, FILES, True, "it") is None


def test_a_file_in_place_of_the_folder_or_of_an_ancestor(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("")
    msg = output_folder_problem("--export-csv", tmp_path / "f", FILES, True, "CSV files")
    fix = "pass a folder path (it is created)"
    assert msg == f"--export-csv {tmp_path / 'f'} is a file, not a folder: {fix}"
    msg = output_folder_problem("--export-csv", tmp_path / "f" / "sub", FILES, True, "CSV files")
    assert msg is not None and msg.startswith(
        f"cannot write CSV files to {tmp_path / 'f' / 'sub'}: "
    )
    assert "is a file, not a folder" in msg
