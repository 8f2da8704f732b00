"""Self-contained scenarios (issue 13, item 3): the nodes, given only the resolved scenario mapping, run on a
copy of the package with no config/ next to it, from a working directory without config/ ("another host
without a checkout"), and give the offline loop's result bit for bit."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ehm.runner import node_env
from ehm.sim.loop import run_scenario
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping, resolve_scenario, scenario_from_mapping

pytestmark = [pytest.mark.ros]
ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import rclpy
import ehm, ehm.config
assert ehm.__file__.startswith(sys.argv[1]), ehm.__file__
assert not ehm.config.CONFIG_DIR.exists(), ehm.config.CONFIG_DIR
from ehm.nodes.inprocess import build_graph, spin_graph
mapping = json.load(open(sys.argv[2]))
ctx = rclpy.Context()
rclpy.init(context=ctx)
nodes = build_graph(mapping, None, context=ctx)
got = []
act = nodes["actuation"]
orig = act._publish_state
def spy():
    orig()
    got.append(act.plant.measure().position.tolist())
act._publish_state = act.gate.start = spy
ok = spin_graph(nodes, "single", context=ctx, timeout=300)
rclpy.shutdown(context=ctx)
print("RESULT " + json.dumps({"ok": ok, "x": got}))
"""


@pytest.mark.parametrize("case", ["case1_constrained", "arm_square"])
def test_nodes_run_from_the_resolved_mapping_alone(case, tmp_path):
    run = next(iter(expand_variants(load_scenario_mapping(ROOT / "config" / "scenarios" / f"{case}.yaml")).values()))
    run = deep_merge(run, {"duration": 0.2})
    resolved = resolve_scenario(run)
    host = tmp_path / "host"
    shutil.copytree(ROOT / "src" / "ehm", host / "src" / "ehm", ignore=shutil.ignore_patterns("__pycache__"))
    (host / "scenario.json").write_text(json.dumps(resolved))
    res = subprocess.run([sys.executable, "-c", CHILD, str(host / "src"), str(host / "scenario.json")],
                         capture_output=True, text=True, timeout=400, cwd=str(host), env=node_env())
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    assert res.returncode == 0 and line, res.stdout[-2000:] + res.stderr[-4000:]
    out = json.loads(line[-1][len("RESULT "):])
    assert out["ok"]
    offline = run_scenario(scenario_from_mapping(run))
    assert np.array_equal(np.array(out["x"]), offline.x), "graph on the resolved mapping != offline loop"
