"""analyze.py / report.py on bags alone (issues 19.2, 19.4, 20.4): a bag carries its run record, so a bag
copied away from its run directory is still analysed as its paper case, with the plant's true θ; a bag
without any scenario is analysed generically and says so; older bags fall back to a scenario.yaml beside
them; every script the README names is executable and answers --help."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from ehm.config import load_yaml
from ehm.nodes.inprocess import run_inprocess
from ehm.runner import node_env
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

pytestmark = [pytest.mark.e2e]
ROOT = Path(__file__).resolve().parents[2]
PY = str(ROOT / ".venv" / "bin" / "python")
#: Long enough for every Case 2 target (they need the run to go past 1 s after the 2 s step).
DURATION = 3.05


def _script(*args, timeout=240):
    return subprocess.run([PY, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=node_env(),
                          cwd="/")


def _strip_run_record(src: Path, dst: Path) -> None:
    """A copy of bag ``src`` as a foreign recorder would leave it: schemas, channels and messages only."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    from ehm.bag import BagWriter

    schemas, channels = {}, {}
    with BagWriter(dst) as out, open(next(src.glob("*.mcap")), "rb") as fh:
        for rec in StreamReader(fh).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, schemas[rec.schema_id])
            elif isinstance(rec, Message):
                topic, msgtype = channels[rec.channel_id]
                out.add_topic(topic, msgtype)
                out.write(topic, rec.log_time, rec.data)


def _record_case2(base: Path) -> tuple[Path, dict]:
    """Case 2's C1 and C2 recorded by the in-process graph (lockstep), 3.05 s each: bag directories only."""
    runs = expand_variants(deep_merge(load_scenario_mapping(ROOT / "config/scenarios/case2_disturbance.yaml"),
                                      {"duration": DURATION}))
    for name in ("C1", "C2"):
        assert run_inprocess(runs[name], base / "rec" / name / "bag", executor="events", timeout=180, run_name=name)
    return base / "rec", runs


@pytest.mark.ros
def test_bags_alone_paper_case_generic_bag_and_old_bag_fallback(tmp_path):
    """One recording (two runs), three readings of it: (1) the bags copied away from their run directories
    are still Case 2, with the true θ from the bag; (2) a copy without any scenario is analysed
    generically, without a single PASS/FAIL; (3) an old bag with a scenario.yaml beside it falls back."""
    rec, runs = _record_case2(tmp_path)

    # (1) a copied bag alone is analysed as its paper case
    copied = tmp_path / "elsewhere"
    for name in ("C1", "C2"):
        shutil.copytree(rec / name / "bag", copied / name / "bag")
    assert not list(copied.rglob("scenario.yaml"))
    r = _script(ROOT / "scripts" / "report.py", copied, "--out", tmp_path / "r.md", "--formats", "png", "pdf")
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads((copied / "analysis" / "metrics.json").read_text())
    assert res["case"] == "disturbance" and res["paper_case"] and res["scenario"] == "case2_disturbance"
    assert {p["source"] for p in res["provenance"].values()} == {"bag"}
    assert res["provenance"]["C1"]["run"] == "C1" and res["provenance"]["C1"]["ehm"]
    assert {t["status"] for t in res["targets"]} <= {"PASS", "FAIL"}, res["targets"]   # all applicable
    assert len(res["targets"]) == 3
    # the true θ of the recorded plant (from the bag's resolved parameters): after the step θ4 = (F0 + 1 kN)/m
    plant = load_yaml(ROOT / runs["C1"]["plant"]["machine"])["plant"]          # the rig as built
    plant = deep_merge(plant, runs["C1"]["plant"].get("overrides", {}))
    p = res["runs"]["C1"]["parameters"]
    assert p["load_per_mass"]["final_true"] == pytest.approx((plant["constant_load"] + 1000.0) / plant["mass"])
    assert p["inv_mass"]["final_true"] == pytest.approx(1.0 / plant["mass"])
    for stem in ("fig5_4_disturbance", "fig5_4_parameters", "actuation_C1", "actuation_C2"):
        for ext in ("png", "pdf"):
            assert (copied / "analysis" / f"{stem}.{ext}").stat().st_size > 10_000, (stem, ext)
    md = (tmp_path / "r.md").read_text()
    assert "from the bag's run record" in md and "![fig5_4_parameters]" in md

    # (2) a bag without any scenario: generic, says so, no targets, --strict passes
    _strip_run_record(rec / "C1" / "bag", tmp_path / "foreign")
    a = _script(ROOT / "scripts" / "analyze.py", tmp_path / "foreign", "--out", tmp_path / "ana", "--strict",
                "--formats", "png", "svg")
    assert a.returncode == 0, a.stdout + a.stderr
    assert "case: generic" in a.stdout and "no scenario" in a.stdout
    assert "[PASS]" not in a.stdout and "[FAIL]" not in a.stdout and "[N/A]" not in a.stdout
    res = json.loads((tmp_path / "ana" / "metrics.json").read_text())
    assert res["case"] == "generic" and not res["paper_case"] and res["targets"] == []
    assert res["runs"]["foreign"]["cylinders"]["cylinder"]["rms_x_minus_xp"] > 0
    assert (tmp_path / "ana" / "overview_foreign.png").is_file() and (tmp_path / "ana" / "actuation_foreign.svg").is_file()
    r = _script(ROOT / "scripts" / "report.py", tmp_path / "foreign", "--out", tmp_path / "f.md", "--formats", "png")
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "f.md").read_text()
    assert "Targets: none (not a paper case)" in md and "no scenario" in md and "FAIL" not in md

    # (3) an old bag (no run record) with the scenario.yaml run.py wrote beside it: C1 alone
    _strip_run_record(rec / "C1" / "bag", tmp_path / "old" / "C1" / "bag")
    (tmp_path / "old" / "C1" / "scenario.yaml").write_text(yaml.safe_dump(runs["C1"]))
    r = _script(ROOT / "scripts" / "report.py", tmp_path / "old" / "C1", "--formats", "png")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "old" / "report.md").is_file()             # default: the inputs' common parent
    res = json.loads((tmp_path / "old" / "C1" / "analysis" / "metrics.json").read_text())
    assert res["case"] == "disturbance" and res["provenance"]["C1"]["source"] == "scenario.yaml"
    assert "parameters" in res["runs"]["C1"]   # the true θ from the repository's machine file
    ratio = [t for t in res["targets"] if t["target"].startswith("C2 residual")][0]
    assert ratio["status"] == "N/A" and "both" in ratio["note"]    # C2 missing: not a failure


def test_report_needs_its_inputs_and_names_a_bad_one(tmp_path):
    r = _script(ROOT / "scripts" / "report.py")
    assert r.returncode == 2 and "INPUT" in r.stderr
    r = _script(ROOT / "scripts" / "report.py", tmp_path)
    assert r.returncode == 2 and "no bag in" in r.stderr


def _readme_scripts() -> list[str]:
    text = (ROOT / "README.md").read_text()
    # helper modules (scripts/_venv.py) are imported by the scripts, not run
    return sorted({n for n in re.findall(r"scripts/([A-Za-z0-9_]+\.(?:py|sh))", text) if not n.startswith("_")})


def test_every_script_the_readme_names_is_executable_and_answers_help():
    names = _readme_scripts()
    assert {"run.py", "analyze.py", "report.py", "replay.py", "bag_recover.py", "sweep.py", "demo.sh",
            "test.sh"} <= set(names), names
    env = node_env()

    def check(name):
        path = ROOT / "scripts" / name
        if not path.is_file():
            return name, "missing", ""
        if not os.access(path, os.X_OK):
            return name, "not executable", ""
        r = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=120, env=env, cwd="/")
        return name, r.returncode, r.stdout + r.stderr

    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(check, names))
    bad = [(n, rc, out[-300:]) for n, rc, out in results if rc != 0 or "usage" not in out.lower()]
    assert not bad, bad
    short = [n for n, _, out in results if len(out.strip().splitlines()) < 3]
    assert not short, f"--help says too little: {short}"
