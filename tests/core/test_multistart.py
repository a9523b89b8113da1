"""The Prony fit's multi-start least squares and its memo of runs.

Truths: a two-minimum problem whose minima are known in closed form; a counter of the
residual's calls (a memoized run calls nothing); a Prony fit with an empty memo against the
same fit with every run memoized (a memo must not change a single bit).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from nbvs_ros.core.identification import multistart
from nbvs_ros.core.identification.multistart import RunMemo, best_run, problem_key
from nbvs_ros.core.identification.prony_fit import fit_prony
from tests.core.test_compliance import make_record
from tests.core.test_prony_fit import noisy_spectrum


class DoubleWell:
    """r(x) = [(x^2 - 1)(x - 3) / 4, 0.1 (x - 1)]: cost minima near x = 1 (0) and x = 3."""

    def __init__(self) -> None:
        self.calls = 0

    def residual(self, x: np.ndarray) -> np.ndarray:
        self.calls += 1
        v = float(x[0])
        return np.array([(v * v - 1.0) * (v - 3.0) / 4.0, 0.1 * (v - 1.0)])

    def jac(self, x: np.ndarray) -> np.ndarray:
        v = float(x[0])
        return np.array([[(3.0 * v * v - 6.0 * v - 1.0) / 4.0], [0.1]])


def test_the_lowest_cost_start_wins_and_a_repeat_runs_nothing() -> None:
    memo, well = RunMemo(), DoubleWell()
    starts = [np.array([3.2]), np.array([0.6])]
    key = problem_key("double well")
    best = best_run(well.residual, well.jac, starts, (-5.0, 5.0), key, memo)
    assert best is not None
    assert best.x[0] == pytest.approx(1.0, abs=1e-9)  # the global minimum, cost 0
    assert best.cost == pytest.approx(0.0, abs=1e-18)
    assert not best.x.flags.writeable
    assert len(memo) == 2
    ran = well.calls
    again = best_run(well.residual, well.jac, starts, (-5.0, 5.0), key, memo)
    assert well.calls == ran and again is best
    # another problem key, or another start, is run
    best_run(well.residual, well.jac, starts[:1], (-5.0, 5.0), problem_key("other"), memo)
    assert well.calls > ran
    ran = well.calls
    best_run(well.residual, well.jac, [np.array([0.7])], (-5.0, 5.0), key, memo)
    assert well.calls > ran


def test_the_memo_forgets_the_least_recently_used_run_first() -> None:
    memo = RunMemo(size=2)
    memo.put(b"a", np.zeros(1), 1.0, True)
    memo.put(b"b", np.zeros(1), 2.0, True)
    assert memo.get(b"a") is not None  # a is now the most recent
    memo.put(b"c", np.zeros(1), 3.0, True)
    assert memo.get(b"b") is None and memo.get(b"a") is not None and len(memo) == 2
    with pytest.raises(ValueError, match="size"):
        RunMemo(size=0)


def test_problem_keys_tell_dtype_shape_and_value_apart() -> None:
    a = np.arange(4.0)
    assert problem_key(a) == problem_key(a.copy())
    assert problem_key(a) != problem_key(a.reshape(2, 2))
    assert problem_key(a) != problem_key(a.astype(np.float32))
    assert problem_key(a, "re") != problem_key(a, "im")
    b = a.copy()
    b[2] = np.nextafter(b[2], 9.0)
    assert problem_key(a) != problem_key(b)


def test_a_memoized_prony_fit_is_bit_identical_to_one_that_runs_everything(monkeypatch) -> None:
    spec = noisy_spectrum(*make_record(), seed=11)
    multistart.RUNS.clear()
    with monkeypatch.context() as m:  # no run is ever found: every start is run
        m.setattr(multistart.RUNS, "get", lambda key: None)
        fresh = fit_prony(spec, method="paper")
    ran: list[int] = []
    real = scipy.optimize.least_squares
    with monkeypatch.context() as m:  # every run of the same fit is found: none is run
        m.setattr(scipy.optimize, "least_squares", lambda *a, **k: ran.append(1) or real(*a, **k))
        memoized = fit_prony(spec, method="paper")
    assert ran == [] and len(multistart.RUNS) > 0
    pairs = ((fresh.series, memoized.series), (fresh.real, memoized.real))
    for a, b in (*pairs, (fresh.imag, memoized.imag)):
        assert a is not None and b is not None
        np.testing.assert_array_equal(
            np.r_[a.J0_per_Pa, a.J_per_Pa, a.tau_s], np.r_[b.J0_per_Pa, b.J_per_Pa, b.tau_s]
        )
    assert fresh.criterion_values == memoized.criterion_values
    assert (fresh.order, fresh.cost, fresh.rms_residual) == (
        memoized.order,
        memoized.cost,
        memoized.rms_residual,
    )
