"""``nbvs demo`` / ``nbvs measure`` trajectory flags: a bad value or combination is one line
and exit status 2 before anything is launched (no ROS: fast; the command in this process,
``cli.main``); the core rule they share."""

from __future__ import annotations

import pytest

from nbvs_ros.core.control.trajectory import TrajectorySettings, check_settings, resolve_settings
from tests.helpers.session_fixtures import run_cli_capsys

BAD = [
    (["--rms", "0"], "--rms"),
    (["--rms", "abc"], "--rms"),
    (["--preload", "-1e-9"], "--preload"),
    (["--duration", "inf"], "--duration"),
    (["--kind", "square"], "--kind"),
    (["--sample-rate", "0"], "--sample-rate"),
    # cross-checks (the core rule, against config/trajectory_server.yaml's defaults)
    (["--preload", "1e-9", "--rms", "5e-10"], "--preload"),  # 1 nN < 5 x 0.5 nN
    (["--rms", "1e-9"], "--preload"),  # default 3 nN preload < 5 x 1 nN
    (["--cutoff", "30000"], "Nyquist"),  # 50 kHz default rate
    (["--cutoff", "5000", "--sample-rate", "8000"], "Nyquist"),
    (["--kind", "white_noise", "--f-min", "20"], "white noise"),
    (["--f-min", "20"], "white noise"),  # the default kind is white noise
    (["--kind", "chirp", "--f-min", "5000"], "--f-min"),  # >= the 4.5 kHz cutoff
    (["--kind", "multisine", "--f-min", "100", "--cutoff", "50"], "--f-min"),
    (["--duration", "1000"], "max_samples"),  # 5e7 samples > 1e7
    (["--duration", "0.001"], "samples"),  # 50 samples < 64
]


def _run(cmd: str, args: list[str], tmp_path, monkeypatch, capsys) -> tuple[int, str, str]:
    monkeypatch.chdir(tmp_path)
    return run_cli_capsys([cmd, *args, "--json", str(tmp_path / "s.json")], capsys)


@pytest.mark.parametrize(("args", "named"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_demo_refuses_bad_trajectory_flags_before_launching(
    tmp_path, monkeypatch, capsys, args, named
):
    code, out, err = _run("demo", args, tmp_path, monkeypatch, capsys)
    assert code == 2, out + err
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1 and named in lines[0], err
    assert "Traceback" not in err and out == ""
    # nothing launched: no node log, no overrides, no JSON, no bag
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_measure_refuses_a_bad_flag_at_parse_time(tmp_path, monkeypatch, capsys):
    code, _out, err = _run("measure", ["--kind", "sawtooth"], tmp_path, monkeypatch, capsys)
    assert code == 2 and "--kind" in err and "chirp" in err


def test_force_preload_lifts_only_the_ratio_rule():
    d = TrajectorySettings()
    with pytest.raises(ValueError, match="preload_N"):
        resolve_settings(d, rms_N=1e-9, preload_N=4e-9)
    s = resolve_settings(d, rms_N=1e-9, preload_N=4e-9, allow_low_preload=True)
    assert s.preload_N == 4e-9
    with pytest.raises(ValueError, match="preload_N"):
        resolve_settings(d, preload_N=0.0, allow_low_preload=True)


def test_unset_settings_take_the_defaults_and_aliases_map_to_core_kinds():
    d = TrajectorySettings(cutoff_Hz=1000.0, sample_rate_Hz=10000.0, duration_s=2.0)
    s = resolve_settings(d, kind="chirp", rms_N=None, f_min_Hz=50.0)
    assert (s.kind, s.cutoff_Hz, s.sample_rate_Hz, s.f_min_Hz) == ("log_chirp", 1000.0, 1e4, 50.0)
    assert s.n_samples == 20000
    assert resolve_settings(d, kind="band_limited_white_noise").kind == "white_noise"


def test_size_limit_is_duration_times_rate():
    s = TrajectorySettings(duration_s=2.0, sample_rate_Hz=50000.0)
    check_settings(s, max_samples=100_000)  # exactly 2 x 50 000
    with pytest.raises(ValueError, match="max_samples"):
        check_settings(s, max_samples=99_999)
