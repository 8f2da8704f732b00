"""The command node's goal inputs in ``trajectory`` mode (thin: the logic is the ROS-free
:class:`~ehm.command.trajectory_goal.TrajectoryGoalExecutor` inside the command layer's source).

- Action server ``~/follow_joint_trajectory`` (``/ehm/command/follow_joint_trajectory`` in the default namespace,
  ehm_msgs/action/FollowJointTrajectory). Every goal is accepted by the action layer and then submitted to
  the executor, so a refused goal ends ABORTED with the executor's error code and message (a plain
  rejection could not say why); the refusal is also logged as an ERROR. Feedback (desired, actual,
  error) at most at the command rate; the result when the executor reports the outcome (success,
  tolerance violation, cancel completed at rest, preemption by a newer goal, e-stop). A cancel request is
  accepted for the active goal: the arm decelerates within the planner's bounds and the goal ends
  CANCELED once at rest.
- Topic ``/ehm/joint_trajectory`` (trajectory_msgs/JointTrajectory): the same validation (a refused
  trajectory is logged as an ERROR with the reason, nothing moves), default tolerances; its outcome is
  logged.

Clock: a goal is submitted at the node's current command time (lockstep: the sim time of the last
command tick; real time: the node's run clock). A header stamp of zero starts the trajectory when it is
accepted; a non-zero stamp is a ROS time — sim time in lockstep, the node clock's time in real time.
"""

from __future__ import annotations

from typing import Callable

from ehm.command.trajectory_goal import ErrorCode, GoalResult
from ehm.nodes import goal_msgs as gm
from ehm.nodes.topics import in_namespace

#: The JointTrajectory input topic.
JOINT_TRAJECTORY_TOPIC = "/ehm/joint_trajectory"   # as in the default namespace (ehm.nodes.topics)
#: The action's name, relative to the node (``/ehm/command/follow_joint_trajectory`` in the default namespace for the command node).
ACTION_NAME = "~/follow_joint_trajectory"


class GoalInterface:
    """Action server and JointTrajectory subscription of a command node whose layer's source executes
    trajectory goals.

    Parameters
    ----------
    node : rclpy Node
    layer : ehm.sim.layers.CommandLayer
        Its ``source`` is a :class:`~ehm.command.goal_source.TrajectoryCommandSource`.
    now : callable
        () -> (t [s] on the layer's clock, stamp [ns] for messages) of the node's current command time.
    lockstep : bool
        Header stamps are sim time (True) or the node clock's time (False).
    feedback_period : float
        Least time [s] between two feedback messages of a goal.
    """

    def __init__(self, node, layer, now: Callable[[], tuple[float, int]], lockstep: bool, feedback_period: float):
        from rclpy.action import ActionServer, CancelResponse, GoalResponse as ActionGoalResponse
        from trajectory_msgs.msg import JointTrajectory

        from ehm.nodes.common import qos

        self.node, self.layer, self.now, self.lockstep = node, layer, now, lockstep
        self.source = layer.source
        self.executor = self.source.executor
        self.feedback_period = float(feedback_period)
        self._CancelResponse = CancelResponse
        self._handles: dict[int, dict] = {}      # executor goal id -> {"handle", "future", "last_fb"}
        self._topic_goals: set[int] = set()
        self.server = ActionServer(node, gm.FollowJointTrajectory, ACTION_NAME, execute_callback=self._execute,
                                   goal_callback=lambda _goal: ActionGoalResponse.ACCEPT,
                                   cancel_callback=self._cancel)
        self.sub = node.create_subscription(JointTrajectory, in_namespace(JOINT_TRAJECTORY_TOPIC, node.get_namespace()),
                                            self._on_trajectory, qos(10))

    # ------------------------------------------------------------------------- clock
    def _start_time(self, stamp, t_now: float):
        """Executor start time [s] of a header stamp (None for zero: start when accepted)."""
        ns = gm.stamp_ns(stamp)
        if ns == 0:
            return None
        if self.lockstep:
            return ns / gm.NS_PER_S
        return t_now + (ns - self.node.get_clock().now().nanoseconds) / gm.NS_PER_S

    def _t(self) -> float:
        return self.layer.source_time(self.now()[0])

    # -------------------------------------------------------------------------- inputs
    def _not_ready(self):
        """Why a goal cannot be taken now ((code, reason)), or None."""
        if not getattr(self.node, "initialised", True):
            return ErrorCode.INVALID_GOAL, "no measured state yet: the command layer has not started"
        if getattr(self.node, "estop", False):   # engaged, even before the next command tick applies it
            return ErrorCode.ESTOP, "e-stop engaged: goals are refused until it is released"
        return None

    def _submit(self, make_goal):
        from ehm.command.trajectory_goal import GoalResponse

        busy = self._not_ready()
        if busy is not None:
            return GoalResponse(False, None, *busy)
        t = self._t()
        return self.executor.submit(make_goal(t), t)

    def _on_trajectory(self, msg) -> None:
        r = self._submit(lambda t: gm.trajectory_to_goal(msg, self._start_time(msg.header.stamp, t)))
        log = self.node.get_logger()
        if not r.accepted:
            log.error(f"rejected joint_trajectory ({r.error_code.name}): {r.error_string}")
            return
        self._topic_goals.add(r.goal_id)
        log.info(f"joint_trajectory accepted as goal {r.goal_id} ({len(msg.points)} points, {list(msg.joint_names)})")
        self.settle()

    async def _execute(self, handle):
        from rclpy.task import Future

        req = handle.request
        r = self._submit(lambda t: gm.action_goal_to_goal(req, self._start_time(req.trajectory.header.stamp, t)))
        log = self.node.get_logger()
        if not r.accepted:
            log.error(f"refused follow_joint_trajectory goal ({r.error_code.name}): {r.error_string}")
            handle.abort()
            return gm.result_msg(r.error_code, r.error_string, tuple(handle.request.trajectory.joint_names))
        log.info(f"follow_joint_trajectory goal accepted as goal {r.goal_id}")
        fut = Future()
        self._handles[r.goal_id] = {"handle": handle, "future": fut, "last_fb": None}
        self.settle()   # the goal it preempted ends now
        return await fut

    def _cancel(self, handle):
        for gid, h in self._handles.items():
            if h["handle"] is handle:
                if self.executor.cancel(self._t(), gid):
                    self.node.get_logger().info(f"goal {gid}: cancel accepted, stopping")
                    return self._CancelResponse.ACCEPT
                break
        return self._CancelResponse.REJECT

    # --------------------------------------------------------------------------- ticks
    def observe(self, t: float, meas) -> None:
        """The measured state at layer time ``t`` [s] (run time): feedback, then outcomes."""
        fb = self.layer.observe(t, meas)
        if fb is not None and fb.goal_id in self._handles:
            h = self._handles[fb.goal_id]
            if h["last_fb"] is None or fb.time - h["last_fb"] >= self.feedback_period - 1e-9:
                h["last_fb"] = fb.time
                h["handle"].publish_feedback(gm.feedback_msg(self.now()[1], fb))
        self.settle()

    def settle(self) -> None:
        """Hand out the outcomes the executor has reported (and log the scheduled goals' submissions)."""
        log = self.node.get_logger()
        for i, r in self.source.take_events():
            if r.accepted:
                log.info(f"scheduled goal {i} accepted as goal {r.goal_id}")
            else:
                log.error(f"scheduled goal {i} refused ({r.error_code.name}): {r.error_string}")
        for res in self.source.take_results():
            self._finish(res)

    def _finish(self, res: GoalResult) -> None:
        log = self.node.get_logger()
        text = f"goal {res.goal_id} {res.status} ({res.error_code.name})" + \
            (f": {res.error_string}" if res.error_string else "")
        if res.error_code == ErrorCode.SUCCESSFUL:   # one severity per call site (rclpy's logger demands it)
            log.info(text)
        else:
            log.warn(text)
        self._topic_goals.discard(res.goal_id)
        h = self._handles.pop(res.goal_id, None)
        if h is None:
            return
        handle = h["handle"]
        if res.status == "succeeded":
            handle.succeed()
        elif res.status == "canceled" and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        h["future"].set_result(gm.result_of(res))
