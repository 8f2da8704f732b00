"""Shared plumbing of the ehm rclpy nodes: parameters, time stamps, QoS, message <-> signal conversion,
and a main() runner with clean shutdown. No algorithm code lives here or in any node.

Timing model (DESIGN.md): in sim-time *lockstep* mode the actuation node owns time; every message carries
the stamp of the control tick k it belongs to (t_k = k * control_period, as integer nanoseconds), and
each node acts on tick k once the upstream messages stamped for that tick have arrived. In *realtime*
mode the same nodes act on wall-clock timers using the latest messages.
"""

from __future__ import annotations

import importlib
import math
import os
import signal
import struct
import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from ehm_msgs.msg import ControllerState, CylinderStateBatch, CylinderTrajectory, HydraulicState, ValveCommand
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ehm.config import ConfigError, from_mapping
from ehm.nodes import SUPERVISOR_ENV
from ehm.rosparams import flatten, unflatten
from ehm.signals import ControlOutput, CylinderMeasurement, PlannedSample
from ehm.sim.layers import NS_PER_S  # one definition of the tick clock

#: History depth of the ehm topics' publishers and subscriptions (messages).
QOS_DEPTH = 10000

#: Topic names of DESIGN.md (default namespace /ehm), and one extension (README "Topics").
TOPICS = {
    "cmd_vel": "/ehm/cmd_vel",
    "setpoints": "/ehm/setpoints",
    "planned": "/ehm/planned",
    "valve_commands": "/ehm/valve_commands",
    "cylinder_states": "/ehm/cylinder_states",
    # extension: the states of planner ticks only (the same messages), the lockstep input of the planner
    # and of the rig's command node; not recorded (its content is on /ehm/cylinder_states)
    "planner_rate_states": "/ehm/cylinder_states/planner_rate",
    # extension: the states of the ticks since the last planner tick in one ehm_msgs/CylinderStateBatch
    # (lockstep), the input of the arm's command node; not recorded either
    "state_batches": "/ehm/cylinder_states/batch",
    "hydraulics": "/ehm/hydraulics",
    "controller_state": "/ehm/controller_state",
    "ee_desired": "/ehm/end_effector/desired",
    "ee_measured": "/ehm/end_effector/measured",
    "estop": "/ehm/estop",
    "clock": "/clock",
}

#: ROS type of every topic (used by the recorder and the replay tool).
TOPIC_TYPES = {
    "/ehm/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/ehm/setpoints": "sensor_msgs/msg/JointState",
    "/ehm/planned": "ehm_msgs/msg/CylinderTrajectory",
    "/ehm/valve_commands": "ehm_msgs/msg/ValveCommand",
    "/ehm/cylinder_states": "sensor_msgs/msg/JointState",
    "/ehm/hydraulics": "ehm_msgs/msg/HydraulicState",
    "/ehm/controller_state": "ehm_msgs/msg/ControllerState",
    "/ehm/end_effector/desired": "geometry_msgs/msg/PoseStamped",
    "/ehm/end_effector/measured": "geometry_msgs/msg/PoseStamped",
    "/ehm/estop": "std_msgs/msg/Bool",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def qos(depth: int = QOS_DEPTH, best_effort: bool = False) -> QoSProfile:
    """Keep-last QoS used on the ehm topics (reliable by default). Deep (10 s at 1 kHz) so that a subscriber
    lagging behind (the recorder on a loaded machine, or during a run advancing without its controller)
    loses nothing, while a writer never blocks: the control loop is never slowed by a slow reader."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE)


CONTROL_TOPICS = ("/ehm/planned", "/ehm/valve_commands", "/ehm/cylinder_states", "/ehm/hydraulics")


class LossyPublisher:
    """A publisher that drops each message with probability ``drop_fraction`` (seeded): fault injection."""

    def __init__(self, publisher, drop_fraction: float, seed: int):
        import random

        self._pub = publisher
        self._p = float(drop_fraction)
        self._rng = random.Random(seed)
        self.dropped = 0
        self.sent = 0

    def publish(self, msg) -> None:
        if self._p > 0.0 and self._rng.random() < self._p:
            self.dropped += 1
            return
        self.sent += 1
        self._pub.publish(msg)


def control_publisher(node, msgtype, topic: str, options):
    """Publisher of a control topic with the graph's QoS choice and, if configured, message loss."""
    pub = node.create_publisher(msgtype, topic, qos(best_effort=options.best_effort))
    if options.drop_fraction > 0.0:
        seed = options.drop_seed * 1000 + CONTROL_TOPICS.index(topic)
        return LossyPublisher(pub, options.drop_fraction, seed)
    return pub


def control_subscription(node, msgtype, topic: str, callback, options):
    """Subscription of a control topic (best effort when the graph uses it; compatible with reliable)."""
    return node.create_subscription(msgtype, topic, callback, qos(best_effort=options.best_effort))


def stamp_ns(data: bytes) -> int | None:
    """The leading builtin_interfaces/Time of a CDR payload (a Header's stamp, Clock.clock), in ns; None
    if the payload is too short."""
    if len(data) < 12:
        return None
    little = data[1] & 0x01
    sec, nsec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return sec * NS_PER_S + nsec


def decimated_subscription(node, msgtype, topic: str, callback, options, accept):
    """A control-topic subscription that deserialises only the messages whose header stamp [ns] passes
    ``accept(stamp_ns)`` and hands those to ``callback(msg)``.

    The others cost a raw-bytes callback and a 12-byte stamp read instead of a full Python message (the
    rig's command node reads the planner-tick states at its own, slower ticks in lockstep). A payload too short to hold a stamp is handed to ``callback`` as well (its
    deserialisation error surfaces there, as for an ordinary subscription)."""
    from rclpy.serialization import deserialize_message

    def raw(data: bytes):
        ns = stamp_ns(data)
        if ns is None or accept(ns):
            callback(deserialize_message(data, msgtype))

    return node.create_subscription(msgtype, topic, raw, qos(best_effort=options.best_effort), raw=True)


def message_class(msgtype: str):
    """'pkg/msg/Type' -> the rclpy message class."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import message type {msgtype!r}: {exc}") from exc


# --- time -----------------------------------------------------------------------------------------------
def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def time_to_ns(t: Time) -> int:
    return int(t.sec) * NS_PER_S + int(t.nanosec)


def header(ns: int, frame_id: str = "base_link") -> Header:
    return Header(stamp=ns_to_time(ns), frame_id=frame_id)


# --- parameters -----------------------------------------------------------------------------------------
def node_config(node: Node) -> dict:
    """All parameters of ``node`` (declared from the params file overrides) as a nested mapping."""
    params = {name: p.value for name, p in node.get_parameters_by_prefix("").items()
              if name not in ("use_sim_time", "start_type_description_service")}
    return unflatten(params)


def load_config(node: Node, cls, key: str | None = None):
    """Typed configuration of a node; a ConfigError is logged (naming the key) and re-raised."""
    data = node_config(node)
    if key is not None:
        data = data.get(key, {})
    try:
        return from_mapping(cls, data, key or "")
    except ConfigError as exc:
        node.get_logger().fatal(f"invalid parameters: {exc}")
        raise


# --- signals <-> messages -------------------------------------------------------------------------------
def finite_array(values: Sequence[float], n: int, what: str) -> np.ndarray:
    """Array of length ``n`` with finite values, else ValueError naming ``what``."""
    a = np.asarray(list(values), dtype=float)
    if a.size != n:
        raise ValueError(f"{what}: expected {n} values, got {a.size}")
    # a finite sum proves every entry finite (cheaper than np.all(np.isfinite) on a few values); an
    # overflowing sum of finite values falls through to the exact test
    if not math.isfinite(float(a.sum())) and not np.all(np.isfinite(a)):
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
    force = meas.head_pressure * np.asarray(head_area) - meas.rod_pressure * np.asarray(rod_area)
    return joint_state_msg(ns, names, meas.position, meas.velocity, force)


def hydraulics_msg(ns: int, names: Sequence[str], meas: CylinderMeasurement, tipping_moment: float = 0.0):
    """/ehm/hydraulics HydraulicState of a measurement (pressures [Pa], flows [m³/s], tipping moment [N·m])."""
    return HydraulicState(header=header(ns), name=list(names),
                        head_pressure=meas.head_pressure.tolist(), rod_pressure=meas.rod_pressure.tolist(),
                        head_flow=meas.head_flow.tolist(), rod_flow=meas.rod_flow.tolist(),
                        supply_pressure=float(meas.supply_pressure), pump_flow=float(meas.pump_flow),
                        load_sensing_pressure=float(meas.load_sensing_pressure),
                        tipping_moment=float(tipping_moment))


def measurement_from_msgs(names: Sequence[str], js, hs, tank_pressure: float = 0.0) -> CylinderMeasurement:
    """CylinderMeasurement from a JointState and a HydraulicState (validated; ValueError if bad)."""
    n = len(names)
    idx = reorder(js.name, names, "cylinder_states")
    pos = finite_array(js.position, n, "cylinder_states.position")[idx]
    vel = finite_array(js.velocity, n, "cylinder_states.velocity")[idx]
    if hs is None:
        nan = np.full(n, np.nan)
        return CylinderMeasurement(pos, vel, nan, nan, tank_pressure=tank_pressure)
    hidx = reorder(hs.name, names, "hydraulics")
    return CylinderMeasurement(
        position=pos, velocity=vel,
        head_pressure=finite_array(hs.head_pressure, n, "hydraulics.head_pressure")[hidx],
        rod_pressure=finite_array(hs.rod_pressure, n, "hydraulics.rod_pressure")[hidx],
        head_flow=np.asarray(hs.head_flow, dtype=float)[hidx] if len(hs.head_flow) == n else np.zeros(n),
        rod_flow=np.asarray(hs.rod_flow, dtype=float)[hidx] if len(hs.rod_flow) == n else np.zeros(n),
        supply_pressure=float(hs.supply_pressure), tank_pressure=tank_pressure,
        pump_flow=float(hs.pump_flow), load_sensing_pressure=float(hs.load_sensing_pressure))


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
    return ValveCommand(header=header(ns), name=list(names), command=[float(c) for c in command], mode=mode)


def controller_state_msg(ns: int, kind: str, names: Sequence[str], ref, out: ControlOutput, parameter_true=None):
    est = np.asarray(out.parameter_estimates, dtype=float).reshape(-1)
    true = [] if parameter_true is None else np.asarray(parameter_true, dtype=float).reshape(-1).tolist()
    load = np.asarray(out.load_force_estimate, dtype=float).reshape(-1)
    return ControllerState(
        header=header(ns), controller=kind, name=list(names),
        reference_position=np.asarray(ref.position, dtype=float).tolist(),
        reference_velocity=np.asarray(ref.velocity, dtype=float).tolist(),
        position_error=np.asarray(out.position_error, dtype=float).tolist(),
        velocity_error=np.asarray(out.velocity_error, dtype=float).tolist(),
        command=np.asarray(out.command, dtype=float).tolist(),
        saturated=[bool(s) for s in np.asarray(out.saturated).reshape(-1)],
        parameter_names=list(out.parameter_names), parameter_estimates=est.tolist(),
        load_force_estimate=load.tolist(), parameter_true=true)


def pose_msg(ns: int, x: float, z: float, pitch: float):
    """PoseStamped in base_link for a planar tool pose (x, z [m], pitch about +y [rad])."""
    m = PoseStamped(header=header(ns))
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), 0.0, float(z)
    m.pose.orientation.w = math.cos(pitch / 2.0)
    m.pose.orientation.y = math.sin(pitch / 2.0)
    return m


# --- process runner -------------------------------------------------------------------------------------
def make_executor(kind: str = "single", context=None):
    """'single' (SingleThreadedExecutor) or 'events' (rclpy.experimental.EventsExecutor; always spun with
    a finite timeout, see ROS_WHEELS.md)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be 'single' or 'events', got {kind!r}")


#: How often [s] a node started by the runner checks that the runner is still alive.
SUPERVISOR_CHECK_PERIOD = 1.0
#: How often [s] the spin loop asks rclpy whether the context is still valid.
OK_CHECK_PERIOD = 0.05


def _supervisor_pid() -> int | None:
    try:
        pid = int(os.environ.get(SUPERVISOR_ENV, ""))
    except ValueError:
        return None
    return pid if pid > 0 else None


def _alive(pid: int) -> bool:
    """True while ``pid`` exists and has not been reaped (a zombie counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().split(b")")[-1].split()[0] != b"Z"
    except OSError:
        return True


def run_node(factory, argv: list[str] | None = None, executor: str = "single") -> int:
    """Create the node from ``factory()``, spin until shutdown/SIGINT/SIGTERM or ``node.done``, return
    the exit code (``node.exit_code`` if set; 2 for a configuration error)."""
    rclpy.init(args=argv if argv is not None else sys.argv)
    stop = {"flag": False}

    def _stop(*_):
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    node = None
    code = 0
    supervisor = _supervisor_pid()
    try:
        try:
            node = factory()
        except (ConfigError, ValueError) as exc:
            print(f"[ehm] configuration error: {exc}", file=sys.stderr, flush=True)
            return 2
        poll_period = getattr(node, "poll_period", 0.0) if callable(getattr(node, "poll", None)) else 0.0
        ex = None
        if not poll_period:
            ex = make_executor(getattr(node, "executor_kind", executor))
            ex.add_node(node)
        last_check = last_ok = time.monotonic()
        monotonic = time.monotonic
        while not stop["flag"] and not getattr(node, "done", False):
            if ex is not None:
                ex.spin_once(timeout_sec=0.05)
            else:  # a polling node (the recorder): batch takes, no executor, no wake-up per message
                node.poll()
                time.sleep(poll_period)
            now = monotonic()
            if now - last_ok > OK_CHECK_PERIOD:   # rclpy.ok() takes a lock: not once per message
                last_ok = now
                if not rclpy.ok():
                    break
            if supervisor is not None and now - last_check > SUPERVISOR_CHECK_PERIOD:
                last_check = now
                if not _alive(supervisor):
                    node.get_logger().error(f"supervising runner (pid {supervisor}) is gone: exiting")
                    code = 4
                    break
        code = code or int(getattr(node, "exit_code", 0) or 0)
        if ex is None:
            node.poll()   # what arrived since the last take
        close = getattr(node, "close", None)
        if callable(close):
            close()
        if ex is not None:
            ex.shutdown(timeout_sec=1.0)
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        if rclpy.ok():
            rclpy.shutdown()
    return code


def node_kwargs(**kwargs) -> dict[str, Any]:
    """Constructor keywords shared by all ehm nodes (parameters come from --params-file overrides, or
    from ``parameter_overrides`` when a test builds the node in-process); extra keywords (context, ...)
    are passed through to rclpy's Node."""
    return {"automatically_declare_parameters_from_overrides": True,
            "allow_undeclared_parameters": True, **kwargs}


def parameter_overrides(config: Mapping[str, Any]) -> list:
    """rclpy Parameters for a nested node configuration (what --params-file would give)."""
    from rclpy.parameter import Parameter

    return [Parameter(name, value=value) for name, value in flatten(config).items()]
