"""Sample map files (heterogeneous simulated samples): geometry, materials, refusals."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from nbvs_ros.io.sample_map import SampleMapError, load_sample_map, parse_sample_map_text

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "config" / "samples" / "two_materials.yaml"
TAU = "[5.08e-5, 4.65e-4, 2.9e-3, 2.53e-2]"
J = "[-2.37e-6, -1.51e-6, -1.53e-6, -2.08e-6]"
BG = f"{{prony: {{j0_per_pa: 9.11e-6, j_per_pa: {J}, tau_s: {TAU}}}}}"
STIFF = "{j0_per_pa: 2.6e-6, j_per_pa: [-1.0e-6], tau_s: [1.0e-3]}"


def _refused(text: str) -> str:
    with pytest.raises(SampleMapError) as info:
        parse_sample_map_text(text, "s.yaml")
    msg = str(info.value)
    assert "\n" not in msg and "s.yaml" in msg, msg
    return msg


def test_the_example_is_the_papers_matrix_with_a_stiffer_circle() -> None:
    m = load_sample_map(EXAMPLE)
    bg = m.material_at(1.0e-6, 0.0)
    inc = m.material_at(0.0, 0.0)
    assert (bg.name, inc.name) == ("matrix", "inclusion")
    # Table II average: J(0) = 9.11 - 2.37 - 1.51 - 1.53 - 2.08 = 1.62 (1e-6 / Pa)
    assert bg.instantaneous_modulus_Pa == pytest.approx(1 / 1.62e-6, rel=1e-12)
    assert bg.relaxed_modulus_Pa == pytest.approx(1 / 9.11e-6, rel=1e-12)
    # inclusion: J(0) = 2.6 - 0.68 - 0.43 - 0.44 - 0.49 = 0.56 (1e-6 / Pa)
    assert inc.instantaneous_modulus_Pa == pytest.approx(1 / 0.56e-6, rel=1e-12)
    assert set(m.materials) == {"matrix", "inclusion"}


def test_circle_edge_is_inside_and_later_regions_win() -> None:
    text = (
        f"background: {BG}\nregions:\n"
        f"  - {{shape: circle, center_m: [0.0, 0.0], radius_m: 5.0e-7, prony: {STIFF}}}\n"
        f"  - {{shape: rectangle, min_m: [1.0e-7, 0.0], max_m: [2.0e-6, 1.0e-6], name: box, "
        f"prony: {STIFF}}}\n"
    )
    m = parse_sample_map_text(text)
    assert m.material_at(-5.0e-7, 0.0).name == "region0"  # on the edge: inside
    assert m.material_at(0.0, -5.0e-7).name == "region0"
    assert m.material_at(0.3e-6, -0.41e-6).name == "background"  # 0.51 um from the centre
    assert m.material_at(0.2e-6, 0.1e-6).name == "box"  # in both: the later one
    assert m.material_at(2.0e-6, 1.0e-6).name == "box"  # the rectangle's corner
    assert m.material_at(2.0e-6 + 1e-12, 1.0e-6).name == "background"
    assert m.material_at(-5.0e-6, 0.0).name == "background"


@pytest.mark.parametrize(
    ("text", "named"),
    [
        (f"background: {BG}\nregion: []\n", "'region'"),
        ("background: {prony: {j0_per_pa: 1e-6, j_per_pa: [], tau_s: [], tua_s: 1}}\n", "tua_s"),
        (
            f"background: {BG}\nregions: [{{shape: circle, center_m: [0, 0], radius_m: 1e-6, "
            f"radius: 2, prony: {STIFF}}}]\n",
            "'radius'",
        ),
        (f"background: {BG}\nregions: [{{shape: hexagon, prony: {STIFF}}}]\n", "hexagon"),
        (
            f"background: {BG}\nregions: [{{shape: circle, center_m: [0, 0], radius_m: -1e-6, "
            f"prony: {STIFF}}}]\n",
            "radius_m",
        ),
        (
            f"background: {BG}\nregions: [{{shape: circle, center_m: [0, .nan], radius_m: 1e-6, "
            f"prony: {STIFF}}}]\n",
            "center_m[1]",
        ),
        (
            f"background: {BG}\nregions: [{{shape: rectangle, min_m: [1, 1], max_m: [0, 2], "
            f"prony: {STIFF}}}]\n",
            "min_m",
        ),
        (
            f"background: {BG}\nregions: [{{shape: circle, center_m: [0, 0], radius_m: 1e-6}}]\n",
            "'prony'",
        ),
        ("background: {prony: {j0_per_pa: 1e-6, j_per_pa: [-2e-6], tau_s: [1e-3]}}\n", "J(0)"),
        (
            "background: {prony: {j0_per_pa: 1e-6, j_per_pa: [-1e-7, 1], tau_s: [1e-3]}}\n",
            "one tau",
        ),
        ("regions: []\n", "'background'"),
        ("- 1\n- 2\n", "top level"),
        ("background: [unclosed\n", "YAML"),
        (
            f"background: {BG}\nregions: [{{shape: circle, center_m: [0, 0], radius_m: 1e-6, "
            f"name: background, prony: {STIFF}}}]\n",
            "named 'background'",
        ),
    ],
)
def test_bad_maps_are_refused_with_one_line_naming_the_key(text: str, named: str) -> None:
    assert named in _refused(text)


def test_a_missing_file_is_one_line(tmp_path) -> None:
    with pytest.raises(SampleMapError, match="cannot read sample map"):
        load_sample_map(tmp_path / "nope.yaml")
    assert math.isfinite(load_sample_map(EXAMPLE).background.prony.J0_per_Pa)
