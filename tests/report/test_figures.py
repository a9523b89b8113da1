"""Report figures render, are labelled and show data; helpers behave."""

from __future__ import annotations

import dataclasses
import io
import sys

import numpy as np
import pytest
from matplotlib.collections import Collection
from matplotlib.figure import Figure

from nbvs_ros.report import figures as F
from nbvs_ros.report.data import select_iteration

from . import example_session

SESSION_FIGURES = [
    F.fig_tracking,
    F.fig_iteration_errors,
    F.fig_frequency_response,
    F.fig_force_spectra,
    F.fig_deflections,
    F.fig_input_output_spectra,
    F.fig_compliance,
    F.fig_prony_fit,
    F.fig_creep,
    F.fig_rheology,
]
COMPARISON_FIGURES = [F.fig_compare_compliance, F.fig_compare_creep]


def _has_data(ax) -> bool:
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        if line.get_label() and y.size and np.isfinite(y).any():
            return True
    return any(isinstance(c, Collection) and len(c.get_paths()) for c in ax.collections)


def _check_figure(fig: Figure) -> None:
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert axes
    assert any(ax.get_xlabel() for ax in axes), "no x label at all"
    for ax in axes:
        ylabel = ax.get_ylabel()
        assert ylabel, "unlabelled y axis"
        assert "(" in ylabel and ")" in ylabel, f"no unit in y label {ylabel!r}"
        assert _has_data(ax), f"axes {ylabel!r} has no data"
    for ax in axes:
        if ax.get_xlabel():
            assert "(" in ax.get_xlabel(), f"no unit in x label {ax.get_xlabel()!r}"
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=40)
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("func", SESSION_FIGURES, ids=lambda f: f.__name__)
def test_session_figure_renders(func) -> None:
    _check_figure(func(example_session()))


@pytest.mark.parametrize("func", COMPARISON_FIGURES, ids=lambda f: f.__name__)
def test_comparison_figure_renders(func) -> None:
    s = example_session()
    other = dataclasses.replace(s, session_id="copy")
    fig = func([s, other])
    _check_figure(fig)
    labels = [t.get_text() for t in fig.get_axes()[0].get_legend().get_texts()]
    assert any("test-1s" in x for x in labels) and any("copy" in x for x in labels)


def test_no_pyplot_imported() -> None:
    had = "matplotlib.pyplot" in sys.modules
    F.fig_creep(example_session())
    if not had:
        assert "matplotlib.pyplot" not in sys.modules


def test_tracking_selects_iteration() -> None:
    s = example_session()
    best = select_iteration(s)
    assert best is not None
    assert best.e2_percent == min(it.e2_percent for it in s.iterations if it.run is not None)
    first = s.iterations[0].iteration
    fig = F.fig_tracking(s, iteration=first)
    assert f"iteration {first}" in fig.get_axes()[0].get_title(loc="left")
    with pytest.raises(ValueError, match="no iteration"):
        F.fig_tracking(s, iteration=999)


def test_tracking_falls_back_to_soft_run() -> None:
    s = example_session()
    bare = dataclasses.replace(
        s, iterations=[dataclasses.replace(it, run=None) for it in s.iterations]
    )
    fig = F.fig_tracking(bare)
    assert "learned input" in fig.get_axes()[0].get_title(loc="left")


def test_compliance_marks_spikes() -> None:
    s = example_session()
    a = s.analysis
    spike = np.zeros(len(a.spectrum), bool)
    spike[[5, 20]] = True
    sp = dataclasses.replace(a.spectrum, spike=spike)
    s2 = dataclasses.replace(s, analysis=dataclasses.replace(a, spectrum=sp))
    for func in (F.fig_compliance, F.fig_prony_fit):
        fig = func(s2)
        labels = [ln.get_label() for ax in fig.get_axes() for ln in ax.get_lines()]
        assert any(lab.startswith("flagged spikes") for lab in labels)


def test_rheology_figure_from_core() -> None:
    s = example_session()
    a = s.analysis
    assert a is not None
    fig = F.fig_rheology(s)
    axm = fig.get_axes()[0]
    assert axm.get_xscale() == "log" and axm.get_yscale() == "log"
    dm = a.dynamic_moduli()
    y = np.asarray(axm.get_lines()[0].get_ydata(), dtype=float)
    np.testing.assert_allclose(y / y[0], dm.storage_Pa / dm.storage_Pa[0], rtol=1e-12)


def test_zoom_window() -> None:
    assert F.zoom_window(6.0) == (2.0, 2.01)
    t0, t1 = F.zoom_window(1.0)
    assert t1 - t0 == pytest.approx(0.01)
    assert 0.0 <= t0 < t1 <= 1.0


def test_envelope_keeps_extremes() -> None:
    rng = np.random.default_rng(1)
    x = np.arange(100_000) / 1e3
    y = rng.standard_normal(x.size)
    idx = F.envelope_indices(x, y, n_points=1000)
    assert idx.size <= 1000
    assert np.all(np.diff(idx) > 0)
    assert np.argmax(y) in idx and np.argmin(y) in idx
    # every bin of the decimation keeps its own extremes
    bins = np.array_split(np.arange(x.size), 500)
    kept = set(idx.tolist())
    assert all(int(b[np.argmax(y[b])]) in kept for b in bins[1:-1])
    assert np.array_equal(F.envelope_indices(x[:50], y[:50], 1000), np.arange(50))
    fl = np.geomspace(0.1, 1e4, 50_000)
    il = F.envelope_indices(fl, y[:50_000], n_points=800, log=True)
    assert il.size <= 800 and np.argmax(y[:50_000]) in il


def test_si_prefixes() -> None:
    assert F.si_prefix([3e-9, -1e-9]) == (pytest.approx(1e9), "n")
    assert F.si_prefix([4.2e-12]) == (pytest.approx(1e12), "p")
    assert F.si_prefix([617e3]) == (pytest.approx(1e-3), "k")
    assert F.si_prefix([]) == (1.0, "")
    assert F.inverse_prefix([9.1e-6, 2e-6]) == (1e6, "M")
    assert F.inverse_prefix(np.array([1e-6 + 1e-7j])) == (1e6, "M")
    assert F.inverse_prefix([5e-4]) == (1e6, "M")
    assert F.inverse_prefix([2e-3]) == (1e3, "k")


def test_force_spectra_of_a_perfectly_tracked_record() -> None:
    """Zero tracking error (measured force == desired force) has no positive error power;
    the figure still draws (it raised 'zero-size array' before)."""
    s = example_session()
    bare = dataclasses.replace(
        s, iterations=[dataclasses.replace(it, run=None) for it in s.iterations]
    )
    n = bare.soft_run.force_N.size
    perfect = dataclasses.replace(bare, desired_force_N=bare.soft_run.force_N.copy()[:n])
    fig = F.fig_force_spectra(perfect)
    _check_figure(fig)
