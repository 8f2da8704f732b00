"""What a run over CAN needs besides the nodes (no ROS import): the bridge of a scenario, the simulated
ECU's command line and environment, and whether SCHED_FIFO is permitted.

A scenario runs over CAN when its ``actuation.kind`` is ``can`` (:class:`ehm.sim.scenario.ActuationConfig`):
the bridge node (``ehm.nodes.can_bridge``) takes the actuation node's place, and with ``actuation.ecu:
simulated`` the run script also starts ``python -m ehm.hardware.ecu`` for the scenario, on the same bus
(``actuation.can`` patches the machine file's ``can:`` section for both). On the ``ehm_loopback``
interface the two processes meet in the run's own directory (``EHM_CAN_LOOPBACK_DIR``), so parallel runs
never share a bus.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Callable, Sequence

from ehm.hardware.bridge import CanBridge
from ehm.hardware.config import CanConfig, cylinder_geometries, load_scenario_can_config
from ehm.hardware.link import open_bus

#: Role of the graph played by the bridge node (the runner starts it in the actuation node's place).
ROLE = "actuation"
#: Module and ROS node name of the bridge node.
BRIDGE_MODULE = "can_bridge"
BRIDGE_NODE_NAME = "can_bridge"


def over_can(scenario) -> bool:
    """Whether the scenario's actuation layer is the CAN bridge."""
    return scenario.actuation.kind == "can"


def scenario_can_config(scenario) -> CanConfig:
    """The ``can:`` section of the scenario's machine with ``actuation.can`` deep-merged onto it."""
    return load_scenario_can_config(scenario.plant, scenario.actuation.can)


def bridge_for_scenario(scenario, bus_factory: Callable = open_bus) -> CanBridge:
    """The bridge core of a scenario: its CAN mapping, the cylinders' areas and strokes from the machine."""
    cfg = scenario_can_config(scenario)
    geo = cylinder_geometries(scenario.plant, cfg.names)
    return CanBridge(cfg, [g.head_area for g in geo], [g.rod_area for g in geo], [g.stroke for g in geo],
                     bus_factory=bus_factory)


def ecu_command(python: str, scenario_file: str | Path, scenario, extra: Sequence[str] = ()) -> list[str]:
    """Command line of the simulated ECU for a scenario (its file, its ``actuation.can`` patch, its
    SCHED_FIFO priority)."""
    return [python, "-m", "ehm.hardware.ecu", "--scenario", str(scenario_file),
            "--can-overrides", json.dumps(scenario.actuation.can), "--fifo", str(scenario.actuation.ecu_fifo),
            *extra]


def run_environment(scenario, directory: str | Path) -> dict[str, str]:
    """Environment entries every process of a run over CAN gets: the loopback bus directory
    ``<directory>/can`` when the bus is ``ehm_loopback`` (else nothing)."""
    if not over_can(scenario) or scenario_can_config(scenario).bus.interface != "ehm_loopback":
        return {}
    return {"EHM_CAN_LOOPBACK_DIR": str(Path(directory) / "can")}


def fifo_permitted(priority: int) -> tuple[bool, str]:
    """Whether a child of this process may run under SCHED_FIFO ``priority``: a trivial child (``true``)
    is spawned with that scheduler; (True, "") or (False, the reason)."""
    if priority <= 0:
        return True, ""
    if not hasattr(os, "posix_spawn") or not hasattr(os, "SCHED_FIFO"):
        return False, "no SCHED_FIFO on this platform"
    import shutil

    true = shutil.which("true") or "/bin/true"
    try:
        pid = os.posix_spawn(true, [true], os.environ, scheduler=(os.SCHED_FIFO, os.sched_param(priority)))
    except OSError as exc:
        return False, str(exc)
    os.waitpid(pid, 0)
    return True, ""


def role_module(role: str, scenario) -> str:
    """Module under ``ehm.nodes`` that plays ``role`` in the scenario's graph (and its ROS node name)."""
    return BRIDGE_MODULE if role == ROLE and over_can(scenario) else role


def start_can_processes(run, env: dict, python: str) -> None:
    """For a :class:`ehm.runner.GraphRun` over CAN: the run's bus environment into ``env`` and, with a
    simulated ECU, the ECU process (``run.procs['ecu']``, log ``<out>/logs/ecu.log``) started before the
    bridge. SCHED_FIFO where permitted, a warning otherwise. Call after the run's directories exist."""
    import subprocess
    import sys

    sc = run.scenario
    env.update(run_environment(sc, run.out))
    if sc.actuation.ecu != "simulated":
        return
    extra = []
    ok, why = fifo_permitted(sc.actuation.ecu_fifo)
    if not ok:
        print(f"[run] warning: SCHED_FIFO priority {sc.actuation.ecu_fifo} not permitted ({why}): the simulated "
              "ECU runs on the normal scheduler (its frames come less regularly on a loaded machine)",
              file=sys.stderr, flush=True)
        extra = ["--fifo", "0"]
    from ehm.config import REPO_ROOT

    cmd = ecu_command(python, Path(run.out).resolve() / "scenario.yaml", sc) + extra
    log = run.out / "logs" / "ecu.log"
    run.logs["ecu"] = log
    with open(log, "wb") as fh:
        run.procs["ecu"] = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=str(REPO_ROOT),
                                            start_new_session=True)
