"""Read a recorded ehm bag into :class:`ehm.rundata.RunData` (no ROS import: rosbags AnyReader)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ehm.bag import read_messages
from ehm.rundata import RunData


def _t(msg) -> float:
    """Stamp [s] computed as ns / 1e9, the same rounding as ehm.sim.layers.tick_time."""
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) / 1e9


def _pitch(q) -> float:
    """Rotation about +y of a quaternion with only (w, y) components (planar tool pose)."""
    return 2.0 * math.atan2(q.y, q.w)


def find_bag(path: str | Path) -> Path:
    """A bag directory: ``path`` itself if it holds metadata.yaml, else ``path/bag``."""
    p = Path(path)
    if (p / "metadata.yaml").is_file():
        return p
    if (p / "bag" / "metadata.yaml").is_file():
        return p / "bag"
    raise FileNotFoundError(f"no rosbag2 directory (metadata.yaml) at {p} or {p / 'bag'}")


#: Topics the analysis reads (the others, e.g. /clock, are not deserialised).
TOPICS = ("/ehm/cylinder_states", "/ehm/hydraulics", "/ehm/controller_state", "/ehm/planned", "/ehm/setpoints",
          "/ehm/end_effector/desired", "/ehm/end_effector/measured")


def command_mode(bag: Path) -> str:
    """The ``mode`` of the run's first valve command ("spool" or "flow"; "" if none was recorded)."""
    for _, _, _, msg in read_messages(bag, ["/ehm/valve_commands"]):
        return str(msg.mode)
    return ""


def load_run(path: str | Path) -> RunData:
    """Time series of one recorded run."""
    bag = find_bag(path)
    states, hyd, ctrl, plans, sps, pdes, pmeas = [], {}, [], [], [], [], []
    names = None
    for topic, _, _, msg in read_messages(bag, TOPICS):
        if topic == "/ehm/cylinder_states":
            states.append(msg)
            names = names or tuple(msg.name)
        elif topic == "/ehm/hydraulics":
            hyd[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = msg
        elif topic == "/ehm/controller_state":
            ctrl.append(msg)
        elif topic == "/ehm/planned":
            plans.append(msg)
        elif topic == "/ehm/setpoints":
            sps.append(msg)
        elif topic == "/ehm/end_effector/desired":
            pdes.append(msg)
        elif topic == "/ehm/end_effector/measured":
            pmeas.append(msg)
    if not states:
        raise ValueError(f"{bag}: no /ehm/cylinder_states messages")
    names = tuple(names)
    n = len(names)

    def order(msg_names):
        return [list(msg_names).index(nm) for nm in names]

    rd = RunData(names=names)
    idx = order(states[0].name)
    rd.t = np.array([_t(m) for m in states])
    rd.x = np.array([np.asarray(m.position)[idx] for m in states])
    rd.v = np.array([np.asarray(m.velocity)[idx] for m in states])
    rd.force = np.array([np.asarray(m.effort)[idx] if len(m.effort) == n else np.full(n, np.nan) for m in states])
    hs = [hyd.get((m.header.stamp.sec, m.header.stamp.nanosec)) for m in states]
    if all(h is not None for h in hs):
        hidx = order(hs[0].name)
        rd.p_head = np.array([np.asarray(h.head_pressure)[hidx] for h in hs])
        rd.p_rod = np.array([np.asarray(h.rod_pressure)[hidx] for h in hs])
        rd.supply_pressure = np.array([h.supply_pressure for h in hs])
        rd.pump_flow = np.array([h.pump_flow for h in hs])
        rd.load_sensing_pressure = np.array([h.load_sensing_pressure for h in hs])
        rd.head_flow = np.array([np.asarray(h.head_flow)[hidx] if len(h.head_flow) == n else np.full(n, np.nan)
                                 for h in hs])
        rd.rod_flow = np.array([np.asarray(h.rod_flow)[hidx] if len(h.rod_flow) == n else np.full(n, np.nan)
                                for h in hs])
        rd.tipping_moment = np.array([h.tipping_moment for h in hs])
    if ctrl:
        cidx = order(ctrl[0].name)
        rd.controller = ctrl[0].controller
        rd.t_ctrl = np.array([_t(m) for m in ctrl])
        rd.ref_x = np.array([np.asarray(m.reference_position)[cidx] for m in ctrl])
        rd.ref_v = np.array([np.asarray(m.reference_velocity)[cidx] for m in ctrl])
        rd.command = np.array([np.asarray(m.command)[cidx] for m in ctrl])
        rd.command_mode = command_mode(bag)
        rd.saturated = np.array([np.asarray(m.saturated, dtype=bool)[cidx] for m in ctrl])
        rd.parameter_names = max((tuple(m.parameter_names) for m in ctrl), key=len)
        p = len(rd.parameter_names)
        if p:   # messages without estimates (neutral ticks of a faulted controller) give NaN rows
            rd.parameter_estimates = np.array([
                np.asarray(m.parameter_estimates).reshape(n, p)[cidx] if len(m.parameter_estimates) == n * p
                else np.full((n, p), np.nan) for m in ctrl])
        rd.load_force_estimate = np.array([np.asarray(m.load_force_estimate)[cidx]
                                           if len(m.load_force_estimate) == n else np.full(n, np.nan)
                                           for m in ctrl])
    if plans:
        pidx = order(plans[0].name)
        rd.t_plan = np.array([_t(m) for m in plans])
        for field in ("position", "velocity", "acceleration", "velocity_min", "velocity_max",
                      "acceleration_min", "acceleration_max"):
            arr = np.array([np.asarray(getattr(m, field))[pidx] for m in plans])
            setattr(rd, {"position": "xp", "velocity": "vp", "acceleration": "ap", "velocity_min": "v_min",
                         "velocity_max": "v_max", "acceleration_min": "a_min",
                         "acceleration_max": "a_max"}[field], arr)
    if sps:
        sidx = order(sps[0].name)
        rd.t_cmd = np.array([_t(m) for m in sps])
        rd.xd = np.array([np.asarray(m.position)[sidx] for m in sps])
        rd.vd = np.array([np.asarray(m.velocity)[sidx] if len(m.velocity) == n else np.zeros(n) for m in sps])
    if pdes:
        rd.pose_desired = np.array([(m.pose.position.x, m.pose.position.z, _pitch(m.pose.orientation))
                                    for m in pdes])
        if len(pdes) != len(rd.t_cmd):   # align by stamp
            tdes = np.array([_t(m) for m in pdes])
            j = np.clip(np.searchsorted(tdes, rd.t_cmd), 0, len(tdes) - 1)
            rd.pose_desired = rd.pose_desired[j]
    if pmeas:
        rd.t_pose = np.array([_t(m) for m in pmeas])
        rd.pose_measured = np.array([(m.pose.position.x, m.pose.position.z, _pitch(m.pose.orientation))
                                     for m in pmeas])
    return rd
