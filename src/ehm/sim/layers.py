"""The four layers as tick-driven objects around the cores (no ROS import).

Each node of the ROS graph owns exactly one of these and calls the same methods, on the same ticks, with
the same values as the offline loop (:mod:`ehm.sim.loop`): that is what makes the graph and the offline
loop give identical results. Time of control tick k is :func:`tick_time` (k, period_ns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehm.signals import ControlOutput, CylinderMeasurement, PlannedSample, Reference

NS_PER_S = 1_000_000_000


def tick_time(k: int, period_ns: int) -> float:
    """Time [s] of control tick ``k`` — the one formula used by the nodes and the offline loop."""
    return (k * period_ns) / NS_PER_S


def period_ns_of(rate_hz: float) -> int:
    p = NS_PER_S / float(rate_hz)
    if rate_hz <= 0 or abs(p - round(p)) > 1e-6:
        raise ValueError(f"rate {rate_hz} Hz must be > 0 and give an integer period in ns")
    return int(round(p))


class CommandLayer:
    """Command layer: a setpoint source sampled at the command ticks.

    E-stop: :meth:`pause` holds the measured positions (zero velocity) and stops the source's clock;
    :meth:`resume` restarts it where it stopped (time-based sources continue from the paused point, teleop
    restarts from the measured pose), so a release causes no jump in the desired trajectory.
    """

    def __init__(self, source, kinematics=None):
        self.source = source
        self.kinematics = kinematics
        self.names = tuple(source.names)
        self._paused_at: float | None = None
        self._offset = 0.0
        self._hold = None

    def reset(self, meas: CylinderMeasurement) -> None:
        self.source.reset(meas.position)

    @property
    def paused(self) -> bool:
        return self._paused_at is not None

    @property
    def _source_handles_estop(self) -> bool:
        """A source that holds and refuses goals itself on an e-stop (trajectory goals): its clock runs on."""
        return bool(getattr(self.source, "handles_estop", False))

    def observe(self, t: float, meas: CylinderMeasurement):
        """Hand the measured state at time ``t`` [s] to a source that monitors it (trajectory goals:
        tolerances, feedback, outcomes); returns its feedback, None for the other sources."""
        observe = getattr(self.source, "observe", None)
        return None if observe is None else observe(self.source_time(t), meas.position, meas.velocity)

    def pause(self, t: float, meas: CylinderMeasurement) -> None:
        """Hold at the measured positions from time ``t`` [s] on (idempotent)."""
        if self._source_handles_estop:
            if self._paused_at is None:
                self._paused_at = float(t)
                self.source.set_estop(self.source_time(t), True, meas.position)
            return
        if self._paused_at is None:
            self._paused_at = float(t)
        from ehm.command import Setpoint

        self._hold = Setpoint(self.names, meas.position, np.zeros(len(self.names)),
                              pose=self.measured_pose(meas), message="e-stop: holding")

    def resume(self, t: float, meas: CylinderMeasurement) -> None:
        """Continue the source from where it was paused (teleop: from the measured pose)."""
        if self._paused_at is None:
            return
        if self._source_handles_estop:
            self._paused_at = None
            self.source.set_estop(self.source_time(t), False, meas.position)
            return
        self._offset += float(t) - self._paused_at
        self._paused_at = None
        if hasattr(self.source, "command"):   # teleop integrates from the measured pose again
            self.source.reset(meas.position)

    def set_estop(self, t: float, meas: CylinderMeasurement, engaged: bool) -> str:
        """Follow the e-stop state at time ``t`` [s]: pause on engagement, resume on release. Returns
        'engaged' / 'released' on a transition, '' otherwise."""
        if engaged and not self.paused:
            self.pause(t, meas)
            return "engaged"
        if not engaged and self.paused:
            self.resume(t, meas)
            return "released"
        return ""

    def source_time(self, t: float) -> float:
        """The source's own clock at run time ``t`` [s] (run time minus the time spent paused)."""
        return float(t) - self._offset

    def tick(self, t: float):
        """The Setpoint for command tick at time ``t`` [s] (the hold setpoint while paused)."""
        if self._paused_at is not None and not self._source_handles_estop:
            return self._hold
        return self.source.sample(self.source_time(t))

    def measured_pose(self, meas: CylinderMeasurement):
        """Tool pose by FK of the measured cylinder positions (None for the rig)."""
        if self.kinematics is None:
            return None
        return self.kinematics.forward(meas.position)


class PlanningLayer:
    """Trajectory-planning layer: holds the latest setpoint and steps the planner at the planner ticks.

    Between command ticks the reference is the last setpoint held (``zoh``: x_d constant, ẋ_d = 0),
    extrapolated with its velocity (``foh``: x_d + ẋ_d·τ, ẋ_d; τ = t − t_sp), or with its velocity and the
    acceleration estimated from the last two setpoint velocities (``soh``: x_d + ẋ_d·τ + ½·ẍ_d·τ²,
    ẋ_d + ẍ_d·τ, ẍ_d = Δẋ_d/Δt_sp, fed to the planner as its reference acceleration). With 20 Hz
    setpoints of an accelerating trajectory, foh leaves a jump of ½·ẍ_d·(50 ms)² at every new setpoint
    that the planner corrects at its acceleration bound (a 20 Hz ripple on ẋ_p); soh removes it to
    O(jerk·(50 ms)³). The first setpoint (and any after a gap of more than 2 command periods) uses foh.
    A setpoint older than one command period (the command node stopped) is not extrapolated further: the
    reference rests where the extrapolation reached after one period ("no setpoints → hold").
    The published sample of planner
    tick i is the planned state *at* tick i with the acceleration held over [t_i, t_i + T): exactly the
    zero-order-hold trajectory of the planner (eq. 3.2), which the controller propagates in between.
    """

    def __init__(self, planner, names, hold: str = "foh", command_period: float | None = None,
                 stroke=None):
        if hold not in ("foh", "zoh", "soh"):
            raise ValueError(f"reference_hold must be 'zoh', 'foh' or 'soh', got {hold!r}")
        self.planner = planner
        self.names = tuple(names)
        #: [0, stroke] per cylinder [m]: setpoints and the extrapolated reference are clipped into it
        self.stroke = None if stroke is None else np.asarray(stroke, dtype=float)
        self.hold = hold
        self.command_period = command_period
        self._sp_t = None
        self._sp_x = None
        self._sp_v = None
        self._sp_a = np.zeros(len(self.names))

    def reset(self, meas: CylinderMeasurement) -> None:
        self.planner.reset(meas.position, meas.velocity)
        self._sp_t = None

    @property
    def observes(self) -> bool:
        """Whether the planner takes the hydraulic state each tick (``bounds: machine``)."""
        return hasattr(self.planner, "observe")

    def observe(self, meas: CylinderMeasurement, tipping_moment: float = 0.0) -> str:
        """Hand the measured cylinder and hydraulic state of this planner tick (pressures [Pa], tipping
        moment [N m]) to a planner that derives its bounds from them; returns '' or why it was rejected
        (the last good observation then stays in force)."""
        if not self.observes:
            return ""
        try:
            self.planner.observe(meas, tipping_moment)
        except ValueError as exc:
            return f"hydraulic state rejected, the last one stays in force: {exc}"
        return ""

    def set_setpoint(self, t: float, setpoint) -> str:
        """Take the setpoint of command tick ``t`` [s]. Positions outside [0, stroke] are clipped into it;
        the returned string says so ('' if nothing was clipped)."""
        t = float(t)
        v = np.asarray(setpoint.velocity, dtype=float)
        x = np.asarray(setpoint.position, dtype=float)
        msg = ""
        if self.stroke is not None:
            clipped = np.clip(x, 0.0, self.stroke)
            if np.any(clipped != x):
                bad = [f"{n}: {xi:.4g} m" for n, xi, ci in zip(self.names, x, clipped) if xi != ci]
                msg = f"setpoint outside the stroke clipped to [0, stroke] ({', '.join(bad)})"
                v = np.where(clipped != x, 0.0, v)
                x = clipped
        a = np.zeros(len(self.names))
        if self.hold == "soh" and self._sp_t is not None:
            gap = t - self._sp_t
            limit = 2.0 * self.command_period if self.command_period else math.inf
            if 0.0 < gap <= limit:
                a = (v - self._sp_v) / gap
        self._sp_t = t
        self._sp_x = x
        self._sp_v = v
        self._sp_a = a
        return msg

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_d, ẋ_d, ẍ_d) handed to the planner at time ``t`` [s]."""
        zero = np.zeros(len(self.names))
        if self._sp_t is None:
            return self.planner.position, zero, zero
        if self.hold == "zoh":
            return self._sp_x, zero, zero
        tau = t - self._sp_t
        if self.command_period is not None and tau > self.command_period:
            # the next setpoint is overdue (command node gone?): hold where the extrapolation got to after one
            # command period, at rest, instead of running away with the last velocity
            x, _, _ = self._extrapolate(self.command_period)
            return x, zero, zero
        x, v, a = self._extrapolate(tau)
        if self.stroke is not None:   # an extrapolation never leads the planner past an end of the stroke
            out = (x < 0.0) | (x > self.stroke)
            if np.any(out):
                x = np.clip(x, 0.0, self.stroke)
                v = np.where(out, 0.0, v)
                a = np.where(out, 0.0, a)
        return x, v, a

    def _extrapolate(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zero = np.zeros(len(self.names))
        if self.hold == "foh":
            return self._sp_x + self._sp_v * tau, self._sp_v, zero
        a = self._sp_a
        return self._sp_x + self._sp_v * tau + 0.5 * a * tau * tau, self._sp_v + a * tau, a

    def freeze(self, meas: CylinderMeasurement) -> PlannedSample:
        """E-stop: put the planner at rest at the measured positions and return that (resting) sample;
        the last setpoint is dropped, so after the release the planner waits for the next one."""
        zero = np.zeros(len(self.names))
        self.planner.reset(meas.position, zero)
        self._sp_t = None
        lo, hi, alo, ahi = self.planner.limits
        return PlannedSample(self.planner.position, zero, zero, lo, hi, alo, ahi)

    def tick(self, t: float) -> PlannedSample:
        x_i, v_i = self.planner.position, self.planner.velocity
        xd, vd, ad = self.reference(t)
        nxt = self.planner.step(xd, vd, ad)
        return PlannedSample(x_i, v_i, nxt.acceleration, nxt.velocity_min, nxt.velocity_max,
                             nxt.acceleration_min, nxt.acceleration_max)


@dataclass
class ControlStep:
    """What the control layer does on one tick: the reference in force, the controller output (the
    valve command), and whether that is the safe state (valves neutral) with the reason."""

    reference: Reference
    output: ControlOutput
    #: '' (the controller's law), 'invalid feedback', 'e-stop', 'no plan' or 'plan stale'
    neutral: str = ""
    #: for the log: what was wrong ('' if nothing)
    detail: str = ""


class ControlLayer:
    """Motion-control layer: propagates the latest planned sample and runs the controller every tick.

    Safety behaviour (:meth:`step`, used by the controller node; the offline loop has no faults and calls
    :meth:`tick`): invalid feedback → valves neutral; e-stop engaged → valves neutral every tick, the
    controller's state (θ̂, integrators) frozen until the release; no plan yet, or the latest plan older
    than ``input_timeout`` [s] → valves neutral. The controller resumes from the next valid inputs (no
    state jumps: the reference is the planner's, and the planner restarts from the measured state).
    """

    def __init__(self, controller, names):
        from ehm.control.reference import ReferencePropagator

        self.controller = controller
        self.names = tuple(names)
        self.propagator = ReferencePropagator(self.names)
        self.mode = getattr(controller, "mode", "spool")
        #: True once :meth:`reset` ran (the node resets from its first valid measurement)
        self.initialised = False

    def reset(self, meas: CylinderMeasurement) -> None:
        self.controller.reset(meas)
        self.initialised = True

    def set_plan(self, t: float, sample: PlannedSample) -> None:
        self.propagator.set_sample(sample, t)

    def tick(self, t: float, meas: CylinderMeasurement, dt: float):
        """(Reference, ControlOutput) at control tick time ``t`` [s]."""
        ref: Reference = self.propagator.reference(t)
        return ref, self.controller.update(ref, meas, dt)

    def neutral(self, reason: str, detail: str = "") -> ControlStep:
        """The safe state: zero valve command; reference and errors NaN (none in force)."""
        n = len(self.names)
        zero, nan = np.zeros(n), np.full(n, np.nan)
        out = ControlOutput(command=zero, mode=self.mode, saturated=np.zeros(n, dtype=bool),
                            position_error=nan, velocity_error=nan, load_force_estimate=nan)
        return ControlStep(Reference(nan, nan, nan), out, reason, detail)

    def _hold_neutral(self, dt: float) -> None:
        """Tell a controller with a model of its own actuator (ARC's spool model and phase lead) that the
        valves are held neutral this tick, so that it resumes from the valves' real state, not from the
        command it last computed (a derivative across the interruption kicked the valve to saturation)."""
        hold = getattr(self.controller, "hold_neutral", None)
        if hold is not None:
            hold(dt)

    def step(self, t: float, meas: CylinderMeasurement | None, dt: float, estop: bool = False,
             input_timeout: float | None = None, feedback_error: str = "") -> ControlStep:
        """One control tick at ``t`` [s] with the safety behaviour of the class docstring. ``meas`` None
        (with ``feedback_error`` saying why) is invalid feedback. ``input_timeout`` None: no staleness check."""
        if meas is None:
            return self.neutral("invalid feedback", feedback_error)
        if not self.initialised:
            self.reset(meas)
        if estop:
            self._hold_neutral(dt)
            return self.neutral("e-stop")
        if input_timeout is not None and self.propagator.is_stale(t, input_timeout):
            self._hold_neutral(dt)
            if self.propagator.sample is None:
                return self.neutral("no plan", "waiting for the first plan")
            return self.neutral("plan stale", f"plan stale at t = {t:.3f} s (age {self.propagator.age(t):.3f} s)")
        ref, out = self.tick(t, meas, dt)
        return ControlStep(ref, out)


@dataclass
class TickSchedule:
    """Which layers act on control tick k (integer ratios of the rates)."""

    planner_every: int
    command_every: int

    def is_command_tick(self, k: int) -> bool:
        return k % self.command_every == 0

    def is_planner_tick(self, k: int) -> bool:
        return k % self.planner_every == 0
