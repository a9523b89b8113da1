#!/usr/bin/env python
"""Regenerate config/<node>.yaml from the nodes' parameter tables (tests check they agree)."""

from __future__ import annotations

import importlib
from pathlib import Path

from nbvs_ros.graph import HARDWARE_NODES, LAUNCHED_NODES
from nbvs_ros.nodes.params import params_yaml

ROOT = Path(__file__).resolve().parent.parent

if __name__ == "__main__":
    for name in LAUNCHED_NODES + HARDWARE_NODES:
        mod = importlib.import_module(f"nbvs_ros.nodes.{name}")
        (ROOT / "config" / f"{name}.yaml").write_text(params_yaml(name, mod.PARAMS))
        print(f"wrote config/{name}.yaml")
