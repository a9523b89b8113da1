"""Table I text of the session: the AC-part errors first, the whole-signal ones in brackets."""

from __future__ import annotations

import re

import numpy as np
import pytest

from nbvs_ros.session.results import format_tables


def _result(iterations: list[dict]) -> dict:
    prony = {
        "J0": 9.11e-6,
        "J0_stderr": 1e-8,
        "J": [-2.37e-6],
        "J_stderr": [1e-8],
        "tau": [5.08e-5],
        "tau_stderr": [1e-7],
    }
    return {
        "miic": {"iterations": iterations},
        "prony": prony,
        "paper": None,
        "order": 1,
        "instantaneous_modulus_Pa": 1.5e5,
        "relaxed_modulus_Pa": 1.1e5,
    }


def test_table_i_shows_the_ac_part_first_and_labels_both() -> None:
    # a desired force on a 3 nN preload and three "measured" records, errors by hand
    rng = np.random.default_rng(0)
    zd = 3e-9 + 0.5e-9 * rng.standard_normal(1000)
    ac = zd - zd.mean()
    its = []
    for k, scale in enumerate((1.2, 0.15, 0.01), start=1):
        e = scale * 0.5e-9 * rng.standard_normal(zd.size)
        its.append(
            {
                "iteration": k,
                "e2_percent": 100 * np.linalg.norm(e) / np.linalg.norm(zd),
                "einf_percent": 100 * np.abs(e).max() / np.abs(zd).max(),
                "e2_ac_percent": 100 * np.linalg.norm(e) / np.linalg.norm(ac),
                "einf_ac_percent": 100 * np.abs(e).max() / np.abs(ac).max(),
            }
        )
    text = format_tables(_result(its))
    lines = text.splitlines()
    title = next(line for line in lines if line.startswith("TABLE I "))
    assert "AC part" in title and "(whole signal" in title
    assert title.index("AC part") < title.index("whole signal")
    for name, ac_key, whole_key in (
        ("E2 (%)", "e2_ac_percent", "e2_percent"),
        ("Einf (%)", "einf_ac_percent", "einf_percent"),
    ):
        row = next(line for line in lines if line.startswith(name))
        pairs = re.findall(r"([\d.]+) \(\s*([\d.]+)\)", row)
        assert len(pairs) == len(its)
        for (first, bracket), it in zip(pairs, its, strict=True):
            assert float(first) == pytest.approx(it[ac_key], abs=0.006)
            assert float(bracket) == pytest.approx(it[whole_key], abs=0.006)
        # the AC part is the larger (undiluted) figure
        assert all(float(a) > float(b) for a, b in pairs)
    # columns line up with the iteration numbers
    head = next(line for line in lines if line.startswith("Iter. No."))
    e2 = next(line for line in lines if line.startswith("E2 (%)"))
    assert len(head) == len(e2)
