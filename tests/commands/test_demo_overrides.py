"""The demo's override params: a rig file's and the trajectory flags' merge per node."""

from __future__ import annotations

from pathlib import Path

import yaml

from nbvs_ros.commands.rigs import graph_overrides as _graph_overrides
from nbvs_ros.io.rig_file import load_rig_file
from nbvs_ros.launch import write_overrides

EXAMPLE = Path(__file__).resolve().parents[2] / "config" / "rigs" / "example_rig.yaml"


def test_rig_file_and_flags_merge_per_node_and_flags_win(tmp_path):
    rig = load_rig_file(EXAMPLE)
    assert rig.overrides["sim_plant"]["noise_v_rms"] > 0  # the rig file sets it: flags win
    flags = {
        "compliance_estimator": {"cutoff_hz": 3000.0},
        "sim_plant": {"sample_rate_hz": 1e5, "noise_v_rms": 0.0},
    }
    kw = _graph_overrides(rig, flags, tmp_path)
    merged = kw["overrides"]
    # Every parameter of both sources is kept; nodes only in one source are kept as they are.
    for node, values in rig.overrides.items():
        for key, value in values.items():
            if key not in flags.get(node, {}):
                assert merged[node][key] == value, (node, key)
    assert merged["compliance_estimator"]["cutoff_hz"] == 3000.0
    assert merged["sim_plant"]["sample_rate_hz"] == 1e5
    assert merged["sim_plant"]["noise_v_rms"] == 0.0
    # What the nodes read back from the written files is the same.
    files = write_overrides(merged, kw["overrides_dir"])
    for node, path in files.items():
        doc = yaml.safe_load(path.read_text())
        assert doc == {node: {"ros__parameters": merged[node]}}


def test_no_rig_and_no_flags_is_no_override():
    assert _graph_overrides(None, {}, None) == {}
