"""Bad values of the session commands are refused at parse time: status 2, one line naming
the flag, the value and the allowed range, within seconds, and nothing is started.  The
command runs in this process (``cli.main``) in the test's empty directory."""

from __future__ import annotations

import pytest

from tests.helpers.session_fixtures import run_cli_capsys

pytestmark = [pytest.mark.fault]

CASES = [
    ("demo", "--iterations", "-1", "1..100"),
    ("demo", "--iterations", "0", "1..100"),
    ("measure", "--iterations", "many", "1..100"),
    ("demo", "--order", "-1", "0..12"),
    ("demo", "--order", "50", "0..12"),
    ("measure", "--order", "13", "0..12"),
    ("demo", "--target-e2", "-3", "0..100 %"),
    ("demo", "--target-e2", "nan", "0..100 %"),
    ("measure", "--target-e2", "inf", "0..100 %"),
    ("demo", "--seed", "-1", "0..4294967295"),
    ("demo", "--seed", str(2**32), "0..4294967295"),
    ("demo", "--session-id", "../../x", "letters, digits"),
    ("measure", "--session-id", "/tmp/x", "letters, digits"),
    ("launch", "--domain-id", "500", "0..232"),
    ("launch", "--domain-id", "-1", "0..232"),
]


@pytest.mark.parametrize("command, flag, value, allowed", CASES)
def test_bad_value_is_refused_before_anything_starts(
    tmp_path, monkeypatch, capsys, command, flag, value, allowed
):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli_capsys([command, f"{flag}={value}"], capsys)
    assert code == 2, out[-1500:] + err[-1500:]
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert f"nbvs {command}: error: argument {flag}:" in line, line
    assert value in line and allowed in line, line
    assert "Traceback" not in err
    assert out == ""  # no 'nbvs demo: session ...' banner: nothing was launched
    assert list(tmp_path.iterdir()) == []  # no node log, no bags, no reports


@pytest.mark.parametrize("value", ["-1", "50"])
def test_analyze_order_is_checked_before_reading_the_input(tmp_path, monkeypatch, capsys, value):
    monkeypatch.chdir(tmp_path)
    code, _out, err = run_cli_capsys(["analyze", "missing.csv", f"--order={value}"], capsys)
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "argument --order:" in lines[0] and "0..12" in lines[0], lines
    assert value in lines[0] and "missing.csv" not in lines[0]


def test_argument_ranges_match_the_core_limits():
    from nbvs_ros.commands import argtypes
    from nbvs_ros.core.identification.prony_fit import MAX_ORDER

    assert argtypes.prony_order(str(MAX_ORDER)) == MAX_ORDER
    with pytest.raises(Exception, match=f"0..{MAX_ORDER}"):
        argtypes.prony_order(str(MAX_ORDER + 1))
