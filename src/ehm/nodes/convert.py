"""Messages <-> the cores' signals (validated: a bad message is a ValueError naming the field)."""

from __future__ import annotations

import array
import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from ehm_msgs.msg import ControllerState, CylinderStateBatch, CylinderTrajectory, HydraulicState, ValveCommand
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ehm.signals import ControlOutput, CylinderMeasurement, PlannedSample
from ehm.sim.layers import NS_PER_S  # one definition of the tick clock


# --- time -----------------------------------------------------------------------------------------------
def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def time_to_ns(t: Time) -> int:
    return int(t.sec) * NS_PER_S + int(t.nanosec)


def header(ns: int, frame_id: str = "base_link") -> Header:
    return Header(stamp=ns_to_time(ns), frame_id=frame_id)


# --- signals <-> messages -------------------------------------------------------------------------------
def finite_array(values: Sequence[float], n: int, what: str) -> np.ndarray:
    """Array of length ``n`` with finite values, else ValueError naming ``what``. At the 1 kHz rate on
    messages' fields (array.array of a few values), so checked without numpy's per-call overhead."""
    if not isinstance(values, (array.array, list, tuple, np.ndarray)):
        values = list(values)
    a = np.array(values, dtype=float)
    if a.ndim != 1 or a.size != n:
        raise ValueError(f"{what}: expected {n} values, got {a.size}")
    if not all(map(math.isfinite, values if isinstance(values, array.array) else a.tolist())):
        raise ValueError(f"{what}: non-finite value in {a.tolist()}")
    return a


def reorder(names_msg: Sequence[str], names: Sequence[str], what: str) -> list[int]:
    """Indices mapping the message's name order onto ``names``; ValueError for unknown/missing names."""
    names_msg = list(names_msg)
    if names_msg == list(names) and len(set(names_msg)) == len(names_msg):
        return list(range(len(names_msg)))   # the usual case: the same order
    if len(set(names_msg)) != len(names_msg):
        raise ValueError(f"{what}: duplicate names {names_msg}")
    missing = [n for n in names if n not in names_msg]
    unknown = [n for n in names_msg if n not in names]
    if missing or unknown:
        raise ValueError(f"{what}: names {names_msg} do not match {list(names)}"
                         f"{' (missing ' + str(missing) + ')' if missing else ''}"
                         f"{' (unknown ' + str(unknown) + ')' if unknown else ''}")
    return [names_msg.index(n) for n in names]


def joint_state_msg(ns: int, names: Sequence[str], position, velocity=(), effort=()):
    return JointState(header=header(ns), name=list(names), position=[float(v) for v in position],
                      velocity=[float(v) for v in velocity], effort=[float(v) for v in effort])


def measurement_msgs(ns: int, names: Sequence[str], meas: CylinderMeasurement, head_area, rod_area,
                     tipping_moment: float = 0.0):
    """(JointState, HydraulicState) for a measurement: :func:`state_msg`, :func:`hydraulics_msg`."""
    return state_msg(ns, names, meas, head_area, rod_area), hydraulics_msg(ns, names, meas, tipping_moment)


def state_msg(ns: int, names: Sequence[str], meas: CylinderMeasurement, head_area, rod_area):
    """/ehm/cylinder_states JointState of a measurement: x [m], ẋ [m/s], effort = P_head*A_head -
    P_rod*A_rod [N] (areas [m²])."""
    js = JointState(header=header(ns), name=list(names))
    _fill_state(js, meas, np.asarray(head_area, dtype=float), np.asarray(rod_area, dtype=float))
    return js


def hydraulics_msg(ns: int, names: Sequence[str], meas: CylinderMeasurement, tipping_moment: float = 0.0):
    """/ehm/hydraulics HydraulicState of a measurement (pressures [Pa], flows [m³/s], tipping moment [N·m])."""
    hs = HydraulicState(header=header(ns), name=list(names))
    _fill_hydraulics(hs, meas, tipping_moment)
    return hs


def _fill_state(js, meas: CylinderMeasurement, head_area: np.ndarray, rod_area: np.ndarray) -> None:
    """The one definition of a JointState's fields for a measurement (state_msg and StateMessages)."""
    js.position = meas.position.tolist()
    js.velocity = meas.velocity.tolist()
    js.effort = (meas.head_pressure * head_area - meas.rod_pressure * rod_area).tolist()


def _fill_hydraulics(hs, meas: CylinderMeasurement, tipping_moment: float) -> None:
    """The one definition of a HydraulicState's fields for a measurement (hydraulics_msg and StateMessages)."""
    hs.head_pressure = meas.head_pressure.tolist()
    hs.rod_pressure = meas.rod_pressure.tolist()
    hs.head_flow = meas.head_flow.tolist()
    hs.rod_flow = meas.rod_flow.tolist()
    hs.supply_pressure = float(meas.supply_pressure)
    hs.pump_flow = float(meas.pump_flow)
    hs.load_sensing_pressure = float(meas.load_sensing_pressure)
    hs.tipping_moment = float(tipping_moment)
    hs.tank_pressure = float(meas.tank_pressure)


class StateMessages:
    """The (JointState, HydraulicState) of :func:`state_msg` and :func:`hydraulics_msg` for a publisher at
    the 1 kHz rate, filled into two message objects made once instead of built anew each period (~13 µs
    against ~55 µs here: the messages' field setters and headers dominate). Only for messages handed to an
    rclpy publisher, which serialises them at ``publish``: a receiver never holds these objects."""

    def __init__(self, names: Sequence[str], head_area, rod_area, frame_id: str = "base_link"):
        self.head_area = np.asarray(head_area, dtype=float)
        self.rod_area = np.asarray(rod_area, dtype=float)
        self.joint_state = JointState(header=Header(frame_id=frame_id), name=list(names))
        self.hydraulics = HydraulicState(header=Header(frame_id=frame_id), name=list(names))

    def fill(self, ns: int, meas: CylinderMeasurement, tipping_moment: float = 0.0):
        """The two messages for ``meas`` at ``ns`` [ns] (the same objects on every call)."""
        js, hs = self.joint_state, self.hydraulics
        _stamp(js.header, ns)
        _stamp(hs.header, ns)
        _fill_state(js, meas, self.head_area, self.rod_area)
        _fill_hydraulics(hs, meas, tipping_moment)
        return js, hs


def measurement_from_msgs(names: Sequence[str], js, hs, tank_pressure: float = 0.0) -> CylinderMeasurement:
    """CylinderMeasurement from a JointState and a HydraulicState (validated; ValueError if bad). The tank
    pressure [Pa] is the HydraulicState's; ``tank_pressure`` only where there is none (``hs`` None)."""
    n = len(names)
    order = _order(js.name, names, "cylinder_states")
    pos = _ordered(finite_array(js.position, n, "cylinder_states.position"), order)
    vel = _ordered(finite_array(js.velocity, n, "cylinder_states.velocity"), order)
    if hs is None:
        nan = np.full(n, np.nan)
        return CylinderMeasurement(pos, vel, nan, nan, tank_pressure=tank_pressure)
    order = _order(hs.name, names, "hydraulics")
    return CylinderMeasurement(
        position=pos, velocity=vel,
        head_pressure=_ordered(finite_array(hs.head_pressure, n, "hydraulics.head_pressure"), order),
        rod_pressure=_ordered(finite_array(hs.rod_pressure, n, "hydraulics.rod_pressure"), order),
        head_flow=_ordered(np.array(hs.head_flow, dtype=float), order) if len(hs.head_flow) == n else np.zeros(n),
        rod_flow=_ordered(np.array(hs.rod_flow, dtype=float), order) if len(hs.rod_flow) == n else np.zeros(n),
        supply_pressure=float(hs.supply_pressure), tank_pressure=float(hs.tank_pressure),
        pump_flow=float(hs.pump_flow), load_sensing_pressure=float(hs.load_sensing_pressure))


def _order(names_msg: Sequence[str], names: Sequence[str], what: str) -> list[int] | None:
    """:func:`reorder`, or None where the message has exactly ``names`` in their order (the usual case)."""
    if len(names_msg) == len(names) and all(a == b for a, b in zip(names_msg, names)):
        return None   # our names are unique (configuration), so equal lists have no duplicates
    return reorder(names_msg, names, what)


def _ordered(a: np.ndarray, order: list[int] | None) -> np.ndarray:
    return a if order is None else a[order]


class StateBatch:
    """The /ehm/cylinder_states messages of consecutive ticks, gathered into one CylinderStateBatch."""

    def __init__(self, names: Sequence[str]):
        self.names = list(names)
        self.clear()

    def clear(self) -> None:
        self._stamps: list[int] = []
        self._pos: list[float] = []
        self._vel: list[float] = []
        self._eff: list[float] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, ns: int, js) -> None:
        """Append the state message ``js`` stamped ``ns`` [ns] (its arrays in ``names`` order)."""
        self._stamps.append(ns)
        self._pos.extend(js.position)
        self._vel.extend(js.velocity)
        self._eff.extend(js.effort)

    def message(self):
        """The CylinderStateBatch of everything added since the last :meth:`clear` (at least one state)."""
        if not self._stamps:
            raise ValueError("an empty state batch has no stamp")
        return CylinderStateBatch(header=header(self._stamps[-1]), name=self.names,
                                  stamp=[ns_to_time(ns) for ns in self._stamps],
                                  position=self._pos, velocity=self._vel, effort=self._eff)


def batch_measurements(names: Sequence[str], msg) -> list[tuple[int, CylinderMeasurement]]:
    """[(stamp [ns], CylinderMeasurement without pressures)] of a CylinderStateBatch, validated as
    :func:`measurement_from_msgs` validates one state (ValueError naming the field if bad)."""
    n, m = len(names), len(msg.stamp)
    if m == 0:
        raise ValueError("state batch: no samples")
    idx = reorder(msg.name, names, "state batch")
    pos = finite_array(msg.position, m * n, "state batch.position").reshape(m, n)[:, idx]
    vel = finite_array(msg.velocity, m * n, "state batch.velocity").reshape(m, n)[:, idx]
    stamps = [time_to_ns(t) for t in msg.stamp]
    if any(b <= a for a, b in zip(stamps, stamps[1:])):
        raise ValueError("state batch: stamps not increasing")
    nan = np.full(n, np.nan)
    return [(ns, CylinderMeasurement(pos[j], vel[j], nan, nan)) for j, ns in enumerate(stamps)]


def planned_msg(ns: int, names: Sequence[str], s: PlannedSample):
    return CylinderTrajectory(
        header=header(ns), name=list(names), position=s.position.tolist(), velocity=s.velocity.tolist(),
        acceleration=s.acceleration.tolist(), velocity_min=s.velocity_min.tolist(),
        velocity_max=s.velocity_max.tolist(), acceleration_min=s.acceleration_min.tolist(),
        acceleration_max=s.acceleration_max.tolist())


def planned_from_msg(names: Sequence[str], msg) -> PlannedSample:
    n = len(names)
    idx = reorder(msg.name, names, "planned")
    f = lambda field: finite_array(getattr(msg, field), n, f"planned.{field}")[idx]  # noqa: E731
    return PlannedSample(f("position"), f("velocity"), f("acceleration"), f("velocity_min"),
                         f("velocity_max"), f("acceleration_min"), f("acceleration_max"))


def valve_msg(ns: int, names: Sequence[str], command, mode: str):
    msg = ValveCommand(header=header(ns), name=list(names))
    _fill_valve(msg, command, mode)
    return msg


def controller_state_msg(ns: int, kind: str, names: Sequence[str], ref, out: ControlOutput, parameter_true=None):
    msg = ControllerState(header=header(ns), controller=kind, name=list(names))
    _fill_controller_state(msg, ref, out, parameter_true)
    return msg


def _fill_valve(msg, command, mode: str) -> None:
    """The one definition of a ValveCommand's fields (valve_msg and ControllerMessages)."""
    msg.command = np.asarray(command, dtype=float).reshape(-1).tolist()
    msg.mode = mode


def _fill_controller_state(msg, ref, out: ControlOutput, parameter_true) -> None:
    """The one definition of a ControllerState's fields (controller_state_msg and ControllerMessages)."""
    msg.reference_position = np.asarray(ref.position, dtype=float).tolist()
    msg.reference_velocity = np.asarray(ref.velocity, dtype=float).tolist()
    msg.position_error = np.asarray(out.position_error, dtype=float).tolist()
    msg.velocity_error = np.asarray(out.velocity_error, dtype=float).tolist()
    msg.command = np.asarray(out.command, dtype=float).tolist()
    msg.saturated = [bool(s) for s in np.asarray(out.saturated).reshape(-1)]
    msg.parameter_names = list(out.parameter_names)
    msg.parameter_estimates = np.asarray(out.parameter_estimates, dtype=float).reshape(-1).tolist()
    msg.load_force_estimate = np.asarray(out.load_force_estimate, dtype=float).reshape(-1).tolist()
    msg.parameter_true = [] if parameter_true is None else np.asarray(parameter_true, dtype=float).reshape(-1).tolist()


class ControllerMessages:
    """The (ValveCommand, ControllerState) of :func:`valve_msg` and :func:`controller_state_msg` for the
    controller's 1 kHz publishers, filled into two message objects made once (as :class:`StateMessages`;
    only for messages handed to an rclpy publisher, which serialises them at ``publish``)."""

    def __init__(self, kind: str, names: Sequence[str], frame_id: str = "base_link"):
        self.valve = ValveCommand(header=Header(frame_id=frame_id), name=list(names))
        self.state = ControllerState(header=Header(frame_id=frame_id), controller=kind, name=list(names))

    def valve_command(self, ns: int, out: ControlOutput):
        """The ValveCommand of the tick at ``ns`` [ns] (the same object on every call)."""
        _stamp(self.valve.header, ns)
        _fill_valve(self.valve, out.command, out.mode)
        return self.valve

    def controller_state(self, ns: int, ref, out: ControlOutput, parameter_true=None):
        """The ControllerState of the tick at ``ns`` [ns] (the same object on every call)."""
        _stamp(self.state.header, ns)
        _fill_controller_state(self.state, ref, out, parameter_true)
        return self.state


def _stamp(h: Header, ns: int) -> None:
    h.stamp.sec, h.stamp.nanosec = divmod(int(ns), NS_PER_S)


def pose_msg(ns: int, x: float, z: float, pitch: float):
    """PoseStamped in base_link for a planar tool pose (x, z [m], pitch about +y [rad])."""
    m = PoseStamped(header=header(ns))
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), 0.0, float(z)
    m.pose.orientation.w = math.cos(pitch / 2.0)
    m.pose.orientation.y = math.sin(pitch / 2.0)
    return m
