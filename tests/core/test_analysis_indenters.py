"""Analysis with a cone or a flat punch: Table II recovered from exact Lee-Radok records.

Truth: ``synthetic_record`` (periodic steady state in the frequency domain,
FFT[h^m] = C (J0 + sum J_i jw tau_i / (1 + jw tau_i)) FFT[P], independent of the estimator)
with Table II of the paper; the estimator must recover both moduli within 1 %.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbvs_ros.core.identification.analysis import (
    AnalysisInputError,
    FitOptions,
    StaticOptions,
    analyze_records,
    make_indenter,
)
from nbvs_ros.core.identification.compliance import compliance_spectrum, three_halves_power
from nbvs_ros.core.model.indenter import Indenter
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
from nbvs_ros.core.physics.synthetic import periodic_indentation_m, synthetic_record

FS = 50_000.0
T2 = TABLE_II_AVERAGE
CONE = Indenter.cone(70.0)
FLAT = Indenter.flat(100e-9)


def record(ind: Indenter, duration_s: float = 2.0, seed: int = 5):
    return synthetic_record(T2, duration_s=duration_s, seed=seed, tip=ind)


def test_synthetic_truth_is_the_frequency_domain_convolution() -> None:
    p, h = record(CONE, duration_s=0.5)
    n = p.size
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / FS)
    J = np.asarray(T2.J_per_Pa)[:, None]
    tau = np.asarray(T2.tau_s)[:, None]
    H = T2.J0_per_Pa + np.sum(J * 1j * w * tau / (1 + 1j * w * tau), axis=0)  # e^{-jwt}
    Y = np.fft.rfft(h**2)
    truth = CONE.constant * H * np.fft.rfft(p)
    np.testing.assert_allclose(Y, truth, rtol=0, atol=1e-9 * np.abs(Y).max())
    # the flat punch is linear: h = C J * P
    h_flat = periodic_indentation_m(p, FS, T2, FLAT)
    assert np.mean(h_flat) == pytest.approx(FLAT.constant * T2.J0_per_Pa * np.mean(p), rel=1e-12)


@pytest.mark.parametrize("ind", [CONE, FLAT], ids=["cone", "flat"])
def test_moduli_recovered_within_1_percent(ind: Indenter) -> None:
    p, h = record(ind)
    res = analyze_records(p, h, FS, ind)
    assert res.instantaneous_modulus_Pa == pytest.approx(T2.instantaneous_modulus_Pa, rel=0.01)
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=0.01)
    assert res.indenter == ind and res.spectrum.exponent == ind.exponent
    assert res.spectrum.contact_constant == ind.constant
    d = json.loads(json.dumps(res.to_dict()))
    assert d["indenter"]["kind"] == ind.kind and d["indenter"]["exponent"] == ind.exponent
    assert d["indenter"]["constant"] == ind.constant and "C1_per_sqrt_m" not in d
    # the same record analysed as if indented by the paper's sphere is far off
    wrong = analyze_records(p, h, FS)
    assert abs(wrong.relaxed_modulus_Pa / T2.relaxed_modulus_Pa - 1) > 0.2


@pytest.mark.parametrize("ind", [CONE, FLAT], ids=["cone", "flat"])
def test_self_consistent_static_with_the_indenters_exponent(ind: Indenter) -> None:
    p, h = record(ind)
    offset = 0.7 * h.min()  # contact point unknown
    static = StaticOptions("self_consistent")
    res = analyze_records(p, h - offset, FS, ind, fit=FitOptions(order=4), static=static)
    assert res.static is not None and res.static.converged
    assert res.static_offset_m == pytest.approx(offset, rel=1e-4)
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=0.01)
    assert res.instantaneous_modulus_Pa == pytest.approx(T2.instantaneous_modulus_Pa, rel=0.01)


def test_paraboloid_path_is_todays_numbers_exactly() -> None:
    p, h = record(Indenter(), duration_s=1.0)
    # today's pipeline, spelled out: h^{3/2} / C1 of the Tip
    old = compliance_spectrum(p, three_halves_power(h)[0], FS, Tip().C1_per_sqrt_m)
    results = [analyze_records(p, h, FS, tip) for tip in (None, Tip(), Indenter())]
    for r in results:
        np.testing.assert_array_equal(r.spectrum.value, old.value)
        np.testing.assert_array_equal(r.spectrum.variance, old.variance)
        assert r.to_dict()["C1_per_sqrt_m"] == Tip().C1_per_sqrt_m
        assert r.C1_per_sqrt_m == Tip().C1_per_sqrt_m
    a, b, c = (np.r_[r.series.J0_per_Pa, r.series.J_per_Pa, r.series.tau_s] for r in results)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)


def test_bad_indenter_is_one_line() -> None:
    p, h = record(CONE, duration_s=0.5)
    with pytest.raises(AnalysisInputError, match="Indenter or a Tip"):
        analyze_records(p, h, FS, "cone")  # type: ignore[arg-type]
    with pytest.raises(AnalysisInputError, match=r"\(0, 90\) deg"):
        make_indenter("cone", half_angle_deg=90.0)
    with pytest.raises(AnalysisInputError, match="--punch-radius applies to the flat punch"):
        make_indenter(punch_radius_m=1e-7, names={"punch_radius_m": "--punch-radius"})


@pytest.mark.slow
@pytest.mark.parametrize("ind", [CONE, FLAT], ids=["cone", "flat"])
def test_simulated_measurement_with_the_indenter(ind: Indenter) -> None:
    """End to end on the simulated rig (MIIC, noise, hard replay): the plant indents with
    ``ind`` and the analysis assumes it; Table II comes back within 1 %."""
    from nbvs_ros.core.control.measurement import simulate_measurement
    from nbvs_ros.core.control.trajectory import band_limited_white_noise
    from nbvs_ros.core.physics.plant import PlantConfig

    m = simulate_measurement(PlantConfig(seed=0, tip=ind), band_limited_white_noise(duration_s=2.0))
    res = m.analysis
    assert res.indenter == ind
    assert res.instantaneous_modulus_Pa == pytest.approx(T2.instantaneous_modulus_Pa, rel=0.01)
    assert res.relaxed_modulus_Pa == pytest.approx(T2.relaxed_modulus_Pa, rel=0.01)
