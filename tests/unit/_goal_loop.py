"""The offline closed loop with the trajectory-goal executor as the command layer's source.

The real planner, controller and plant of a shipped scenario (built by :class:`ehm.sim.loop.ClosedLoop`),
stepped tick by tick in the loop's order, with the executor observing every measured state (as the
command node will, at the control rate) and goals / cancels / e-stops injected at chosen times. The e-stop
is applied as the graph applies it (README "Safety"): the executor holds the measured positions (it is
the command layer's source and handles the e-stop itself, so the layer's own pause is not used), the
planner is frozen at rest at the measured state, the valves are neutral.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ehm.command.trajectory_goal import MotionLimits, TrajectoryGoalExecutor, TrajectoryGoalParams
from ehm.config import CONFIG_DIR, load
from ehm.sim import build
from ehm.sim.layers import CommandLayer, tick_time
from ehm.sim.loop import ClosedLoop
from ehm.sim.scenario import load_runs

GOAL_PARAMS = CONFIG_DIR / "command" / "trajectory_goal.yaml"


def goal_params(**overrides) -> TrajectoryGoalParams:
    p = load(TrajectoryGoalParams, GOAL_PARAMS, "trajectory_goal")
    if overrides:
        import dataclasses

        p = dataclasses.replace(p, **overrides)
    return p


@dataclass
class Trace:
    t: list = field(default_factory=list)          # control ticks [s]
    x: list = field(default_factory=list)          # measured positions [m]
    v: list = field(default_factory=list)          # measured velocities [m/s]
    t_cmd: list = field(default_factory=list)      # command ticks [s]
    xd: list = field(default_factory=list)         # setpoints x_d [m]
    vd: list = field(default_factory=list)         # setpoints ẋ_d [m/s]
    t_plan: list = field(default_factory=list)     # planner ticks [s]
    xp: list = field(default_factory=list)
    vp: list = field(default_factory=list)
    ap: list = field(default_factory=list)         # planned ẍ_p [m/s²]
    feedback: list = field(default_factory=list)   # GoalFeedback of every tick with an active goal

    def arrays(self, name):
        return np.array(getattr(self, name))


class GoalLoop:
    """``loop.run_until(t)`` advances the closed loop; ``loop.executor`` takes goals in between."""

    def __init__(self, scenario: str = "arm_square", variant: str = "C1", params: TrajectoryGoalParams | None = None):
        runs = load_runs(CONFIG_DIR / "scenarios" / f"{scenario}.yaml")
        self.scenario = runs[variant]
        self.cl = ClosedLoop(self.scenario)
        self.limits = MotionLimits.of(build.planner_envelope(self.scenario))   # resolved (bounds: machine)
        self.executor = TrajectoryGoalExecutor(params or goal_params(), self.limits, self.scenario.names,
                                               build.strokes(self.cl.plant), self.cl.kinematics)
        self.command = CommandLayer(self.executor, self.cl.kinematics)
        self.kinematics = self.cl.kinematics
        self.k = 0
        self.estop = False
        self.trace = Trace()
        self.results = []
        self._meas = None

    @property
    def t(self) -> float:
        """Time of the next tick [s]."""
        return tick_time(self.k, self.cl.period_ns)

    @property
    def measurement(self):
        """The measured state of the next tick."""
        return self.cl.plant.measure()

    def set_estop(self, engaged: bool) -> None:
        self.executor.set_estop(self.t, engaged, self.cl.plant.measure().position)
        self.estop = engaged

    def step(self) -> None:
        cl, k = self.cl, self.k
        tk = tick_time(k, cl.period_ns)
        meas = cl.plant.measure()
        if k == 0:
            self.command.reset(meas)
            cl.planning.reset(meas)
            cl.control.reset(meas)
        fb = self.executor.observe(tk, meas.position, meas.velocity)
        if fb is not None:
            self.trace.feedback.append(fb)
        self.results += self.executor.take_results()
        tr = self.trace
        tr.t.append(tk)
        tr.x.append(meas.position.copy())
        tr.v.append(meas.velocity.copy())
        if cl.schedule.is_command_tick(k):
            sp = self.command.tick(tk)
            cl.planning.set_setpoint(tk, sp)
            tr.t_cmd.append(tk)
            tr.xd.append(sp.position.copy())
            tr.vd.append(sp.velocity.copy())
        if cl.schedule.is_planner_tick(k):
            s = cl.planning.freeze(meas) if self.estop else cl.planning.tick(tk)
            cl.control.set_plan(tk, s)
            tr.t_plan.append(tk)
            tr.xp.append(np.array(s.position, dtype=float))
            tr.vp.append(np.array(s.velocity, dtype=float))
            tr.ap.append(np.array(s.acceleration, dtype=float))
        _, out = cl.control.tick(tk, meas, cl.dt)
        command = np.zeros_like(out.command) if self.estop else out.command
        cl.plant.step(command, cl.dt)
        self.k += 1

    def run_until(self, t_end: float) -> None:
        """Step every tick with t < t_end [s]."""
        while self.t < t_end - 1e-12:
            self.step()

    def submit(self, goal):
        """Submit ``goal`` at the next tick's time."""
        return self.executor.submit(goal, self.t)

    def result(self, goal_id):
        """The result of goal ``goal_id`` (None if it has not ended)."""
        for r in self.results:
            if r.goal_id == goal_id:
                return r
        return None

    def run_until_result(self, goal_id, t_max: float):
        """Step until goal ``goal_id`` ends (its result) or t_max [s] (None)."""
        while self.t < t_max and self.result(goal_id) is None:
            self.step()
        return self.result(goal_id)

    def planned_within_bounds(self, slack: float = 1e-9) -> bool:
        """Every planned ẋ_p, ẍ_p inside the planner's static bounds."""
        vp, ap = self.trace.arrays("vp"), self.trace.arrays("ap")
        lim = self.limits
        return bool(np.all(vp >= np.array(lim.v_min) - slack) and np.all(vp <= np.array(lim.v_max) + slack)
                    and np.all(ap >= np.array(lim.a_min) - slack) and np.all(ap <= np.array(lim.a_max) + slack))
