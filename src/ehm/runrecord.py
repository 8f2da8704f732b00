"""The run record: what produced a bag, stored inside the bag (no ROS import).

The recorder writes it into every bag it records (``ehm.nodes.recorder``), so that the bag alone is
enough to analyse the run (``scripts/analyze.py``, ``scripts/report.py``), however the repository's
config files change afterwards:

- the MCAP attachment ``ehm/run_record.yaml`` (media type ``application/yaml``): the whole record, a
  mapping with

  ``format``     ``ehm.run_record/1``;
  ``run``        the run's name (the scenario's name, or its variant: ``C1``);
  ``scenario``   the run's scenario mapping as the nodes got it (variant merged, command-line overrides
                 such as ``--duration`` applied);
  ``resolved``   what the scenario's file references resolved to when it was recorded: ``plant`` (the
                 plant's true parameters: the machine file's ``plant`` section with the scenario's
                 overrides), ``hydraulics`` (arm only, likewise), ``controller`` (the controller's
                 parameters: its params file section with the overrides) and ``files`` (every config
                 file the scenario names, parsed, by the path the scenario gives);
  ``software``   ehm's version, the git commit of the tree and whether it had uncommitted changes, the
                 Python version and the versions of the libraries that shape the results;
  ``recorded_at`` UTC time the record was made (ISO 8601);

- the MCAP metadata record ``ehm`` (flat strings: run, scenario, description, ehm_version, git_commit,
  git_dirty, recorded_at), visible in ``mcap info`` and Foxglove;
- ``custom_data`` of metadata.yaml: ``ehm.run``, ``ehm.scenario``, ``ehm.version``, ``ehm.git_commit``.

:func:`load_record` reads it back; for bags recorded before runs carried it, it falls back to the
``scenario.yaml`` that ``scripts/run.py`` writes beside each bag (then ``resolved`` is absent and the
plant parameters come from the repository's current config files).
"""

from __future__ import annotations

import datetime
import platform
import subprocess
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any, Mapping, Optional

import yaml

from ehm import __version__
from ehm.config import REPO_ROOT, load_yaml

FORMAT = "ehm.run_record/1"
#: MCAP attachment holding the run record.
ATTACHMENT = "ehm/run_record.yaml"
MEDIA_TYPE = "application/yaml"
#: MCAP metadata record with the record's summary.
METADATA_RECORD = "ehm"
#: Libraries whose versions are recorded (the numerics and the bag tooling).
_PACKAGES = ("numpy", "scipy", "numba", "rosbags", "mcap", "mcap-ros2-support", "ros-jazzy-rclpy")


def _git(*args: str) -> Optional[str]:
    try:
        r = subprocess.run(["git", "-C", str(REPO_ROOT), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def software_version() -> dict:
    """ehm's version, its git commit (None outside a git checkout) and dirty flag, Python, libraries."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    packages = {}
    for p in _PACKAGES:
        try:
            packages[p] = importlib_metadata.version(p)
        except importlib_metadata.PackageNotFoundError:
            pass
    return {"ehm": __version__, "git_commit": commit, "git_dirty": bool(status) if status is not None else None,
            "python": platform.python_version(), "packages": packages}


def _files_of(mapping: Mapping[str, Any]) -> dict[str, str]:
    """The config files a scenario mapping names: {path as written: resolved path}."""
    from ehm.sim.scenario import resolve_path

    plant = mapping.get("plant") or {}
    ctrl = mapping.get("controller") or {}
    named = [plant.get("machine"), plant.get("hydraulics"), ctrl.get("params_file")]
    if ctrl.get("kind") and not ctrl.get("params_file"):
        section = "arc" if ctrl["kind"] == "drc" else ctrl["kind"]
        named.append(f"config/control/{section}.yaml")
    return {str(p): str(resolve_path(p)) for p in named if p}


def run_record(name: str, mapping: Mapping[str, Any]) -> dict:
    """The run record of the run ``name`` of scenario ``mapping`` (see the module docstring).

    Raises ehm.config.ConfigError if the mapping is not a valid scenario."""
    from ehm.sim.build import plant_mapping
    from ehm.sim.scenario import deep_merge, scenario_from_mapping, unresolved

    sc = scenario_from_mapping(mapping)
    resolved: dict[str, Any] = {"plant": plant_mapping(sc.plant)}
    if sc.plant.hydraulics or sc.plant.hydraulics_data:
        data = sc.plant.hydraulics_mapping()
        resolved["hydraulics"] = deep_merge(data.get("hydraulics", data), sc.plant.overrides)
    resolved["controller"] = sc.controller.params()
    # a resolved scenario (ehm.sim.scenario.resolve_scenario) carries its files: nothing is read from disk
    inline = {str(sc.plant.machine): sc.plant.machine_data, str(sc.plant.hydraulics): sc.plant.hydraulics_data,
              str(sc.controller.params_path): sc.controller.params_data}
    resolved["files"] = {key: inline.get(key) or load_yaml(path) for key, path in _files_of(mapping).items()}
    return {"format": FORMAT, "run": str(name), "scenario": unresolved(mapping), "resolved": resolved,
            "software": software_version(),
            "recorded_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def dump(record: Mapping[str, Any]) -> bytes:
    return yaml.safe_dump(dict(record), sort_keys=False).encode()


def summary(record: Mapping[str, Any]) -> dict[str, str]:
    """The flat string summary of the MCAP metadata record ``ehm``."""
    sc, sw = record.get("scenario") or {}, record.get("software") or {}
    return {"run": str(record.get("run", "")), "scenario": str(sc.get("name", "")),
            "description": str(sc.get("description", "")), "ehm_version": str(sw.get("ehm", "")),
            "git_commit": str(sw.get("git_commit") or ""), "git_dirty": str(sw.get("git_dirty")),
            "recorded_at": str(record.get("recorded_at", ""))}


def custom_data(record: Mapping[str, Any]) -> dict[str, str]:
    """The ``custom_data`` entries of metadata.yaml."""
    s = summary(record)
    return {"ehm.run": s["run"], "ehm.scenario": s["scenario"], "ehm.version": s["ehm_version"],
            "ehm.git_commit": s["git_commit"]}


def load_record(bag: str | Path) -> tuple[Optional[dict], str]:
    """``(record, source)`` of a bag directory: the record inside the bag (source ``"bag"``), else a
    record built from a ``scenario.yaml`` beside the bag or its run directory (source
    ``"scenario.yaml"``; no ``resolved`` part), else ``(None, "none")``."""
    from ehm.bag import read_attachments

    bag = Path(bag)
    try:
        data = read_attachments(bag).get(ATTACHMENT)
    except FileNotFoundError:
        data = None
    if data is not None:
        rec = yaml.safe_load(data.decode())
        if isinstance(rec, dict) and rec.get("format") == FORMAT:
            return rec, "bag"
    for d in (bag, bag.parent):
        f = d / "scenario.yaml"
        if f.is_file():
            sc = yaml.safe_load(f.read_text())
            if isinstance(sc, dict):
                return {"format": "scenario.yaml", "run": (bag.parent if bag.name == "bag" else bag).name,
                        "scenario": sc}, "scenario.yaml"
    return None, "none"


def plant_parameters(record: Mapping[str, Any]) -> dict:
    """The plant's true parameter mapping of a record: the one stored in the bag, or (an old bag with
    only a scenario.yaml) the repository's current machine file with the scenario's overrides."""
    resolved = record.get("resolved") or {}
    if "plant" in resolved:
        return dict(resolved["plant"])
    from ehm.sim.build import plant_mapping
    from ehm.sim.scenario import scenario_from_mapping

    return plant_mapping(scenario_from_mapping(record["scenario"]).plant)
