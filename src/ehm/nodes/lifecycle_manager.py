"""Lifecycle manager of a graph: drives its managed nodes (:mod:`ehm.nodes.managed`) through their
lifecycle services and reports a node stuck in a transition.

    python -m ehm.nodes.lifecycle_manager --nodes controller actuation [--start-timeout 60]
        [--transition-timeout 10] [--once] --ros-args -r __ns:=/ehm

1. For each node in order (the controller before the actuation node: the valves are enabled, and in
   lockstep the run starts, only once the controller is active), wait up to ``--start-timeout`` [s wall]
   for its ``<ns>/<node>/change_state`` service (the node process is still starting), then call
   *configure* and *activate*, each answered within ``--transition-timeout`` [s wall].
2. Print ``[lifecycle] all active`` and wait until asked to stop (SIGINT/SIGTERM, the supervising runner
   gone); with ``--once`` exit at once.
3. At the stop, *deactivate* the nodes in reverse order (valves neutral), those still there; exit.

Exit codes: 0 all done; :data:`EXIT_NO_SERVICE` a node offers no lifecycle service in time;
:data:`EXIT_STUCK` a node did not answer a transition in time (stuck in it); :data:`EXIT_FAILED` a transition
failed. Every error is one line ``[lifecycle] error: <node> ...`` naming the node and the transition
(the runner shows it).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

#: Exit code: a node's lifecycle service did not appear within the start timeout.
EXIT_NO_SERVICE = 5
#: Exit code: a node did not answer a transition within the transition timeout.
EXIT_STUCK = 6
#: Exit code: a transition returned failure.
EXIT_FAILED = 7
#: Prefix of every line the manager prints (the runner looks for "[lifecycle] error:").
PREFIX = "[lifecycle]"
#: Default wait [s wall] for a node's lifecycle services (as node.startup_timeout: a node still starting).
START_TIMEOUT = 60.0
#: Default wait [s wall] for the answer to one transition (the callbacks only switch the stop reason: ms).
TRANSITION_TIMEOUT = 10.0
#: Wait [s wall] at the stop for the deactivation of a node (shorter: the runner's stop grace is 5 s).
STOP_TRANSITION_TIMEOUT = 1.0
#: Wait [s wall] for one answer before the state is asked (again): answers can be lost right after discovery.
ANSWER_WAIT = 0.5
#: State a node is in after a successful transition.
GOAL = {"configure": "inactive", "activate": "active", "deactivate": "inactive", "cleanup": "unconfigured"}
#: Spin period [s] of the waits.
SPIN = 0.02


class TransitionError(RuntimeError):
    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code = code


class LifecycleManager:
    """Lifecycle service clients of the managed nodes ``names`` (node names in ``node``'s namespace)."""

    def __init__(self, node, executor, names, stop=lambda: False):
        from lifecycle_msgs.srv import ChangeState, GetState

        self.node, self.executor, self.names, self.stop = node, executor, list(names), stop
        ns = node.get_namespace().rstrip("/")
        self.fq = {n: f"{ns}/{n}" for n in self.names}
        self.change = {n: node.create_client(ChangeState, f"{self.fq[n]}/change_state") for n in self.names}
        self.get = {n: node.create_client(GetState, f"{self.fq[n]}/get_state") for n in self.names}

    def _spin_until(self, done, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end or self.stop():
                return False
            self.executor.spin_once(timeout_sec=SPIN)
        return True

    def wait_for_service(self, name: str, timeout: float) -> None:
        t0 = time.monotonic()
        if not self._spin_until(lambda: self.change[name].service_is_ready() and self.get[name].service_is_ready(),
                                timeout):
            raise TransitionError(EXIT_NO_SERVICE, f"{self.fq[name]}: no lifecycle service "
                                  f"({self.fq[name]}/change_state) within {timeout:g} s "
                                  f"({time.monotonic() - t0:.1f} s waited)")

    def state(self, name: str, timeout: float) -> str:
        """The node's lifecycle state label ("unknown" without an answer within ``timeout`` [s]). Asked
        again every :data:`ANSWER_WAIT` s: an answer can be lost while a new client's response path is not
        matched yet (a ROS 2 service is "ready" once its request path is)."""
        from lifecycle_msgs.srv import GetState

        end = time.monotonic() + timeout
        attempt = 0
        while True:
            attempt += 1
            fut = self.get[name].call_async(GetState.Request())
            if self._spin_until(fut.done, min(ANSWER_WAIT, max(0.0, end - time.monotonic()))) \
                    and fut.result() is not None:
                if attempt > 1:
                    print(f"{PREFIX} {self.fq[name]}: get_state answered at attempt {attempt}", flush=True)
                return fut.result().current_state.label
            self.get[name].remove_pending_request(fut)
            if time.monotonic() >= end or self.stop():
                return "unknown"

    def transition(self, name: str, label: str, timeout: float) -> float:
        """Call transition ``label`` of node ``name``; its duration [s]. Raises TransitionError: stuck (no
        answer and the node not in the transition's goal state within ``timeout`` [s]) or failed."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        t0 = time.monotonic()
        end = t0 + timeout
        fut = self.change[name].call_async(ChangeState.Request(transition=Transition(label=label)))
        answered = self._spin_until(fut.done, min(ANSWER_WAIT, timeout))
        while not answered and time.monotonic() < end and not self.stop():
            # no answer yet: the node is busy in the transition, or its answer was lost (a new client):
            # its state tells (a node stuck in a callback answers neither)
            if self.state(name, min(ANSWER_WAIT, max(0.0, end - time.monotonic()))) == GOAL[label]:
                self.change[name].remove_pending_request(fut)
                print(f"{PREFIX} {self.fq[name]}: no answer to {label}, but in state '{GOAL[label]}' "
                      f"(the answer was lost)", flush=True)
                return time.monotonic() - t0
            answered = fut.done()
        if not answered:
            self.change[name].remove_pending_request(fut)
            raise TransitionError(EXIT_STUCK, f"{self.fq[name]} stuck in transition '{label}': no answer "
                                  f"within {timeout:g} s")
        if fut.result() is None or not fut.result().success:
            state = self.state(name, min(timeout, 2.0))
            raise TransitionError(EXIT_FAILED, f"{self.fq[name]}: transition '{label}' failed "
                                  f"(state now '{state}')")
        return time.monotonic() - t0

    def bring_up(self, start_timeout: float, transition_timeout: float) -> None:
        for name in self.names:
            self.wait_for_service(name, start_timeout)
            state = self.state(name, transition_timeout)
            steps = {"unconfigured": ("configure", "activate"), "inactive": ("activate",)}.get(state, ())
            if state not in ("unconfigured", "inactive", "active"):
                raise TransitionError(EXIT_FAILED, f"{self.fq[name]}: in state '{state}', cannot be activated")
            for label in steps:
                dt = self.transition(name, label, transition_timeout)
                print(f"{PREFIX} {self.fq[name]}: {label} ok ({dt * 1e3:.0f} ms)", flush=True)
            if not steps:
                print(f"{PREFIX} {self.fq[name]}: already active", flush=True)

    def bring_down(self, timeout: float) -> list[str]:
        """Deactivate the nodes still there, in reverse order; the errors (texts)."""
        errors = []
        for name in reversed(self.names):
            if not self.change[name].service_is_ready():
                print(f"{PREFIX} {self.fq[name]}: gone (nothing to deactivate)", flush=True)
                continue
            try:
                self.transition(name, "deactivate", timeout)
                print(f"{PREFIX} {self.fq[name]}: deactivate ok (valves neutral)", flush=True)
            except TransitionError as exc:
                if self.state(name, 0.2) in ("inactive", "unconfigured", "finalized"):
                    continue
                errors.append(str(exc))
        return errors


def main(argv=None) -> int:
    import rclpy

    from ehm.nodes.process import _alive, _supervisor_pid, make_executor
    from ehm.stacks import dump_stacks_on_signal

    argv = list(sys.argv if argv is None else argv)
    ros_args = rclpy.utilities.remove_ros_args(argv)[1:]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nodes", nargs="+", required=True, help="managed node names, in activation order")
    ap.add_argument("--start-timeout", type=float, default=START_TIMEOUT)
    ap.add_argument("--transition-timeout", type=float, default=TRANSITION_TIMEOUT)
    ap.add_argument("--once", action="store_true", help="exit once all are active (no deactivation)")
    a = ap.parse_args(ros_args)
    stopping = {"flag": False}

    def _stop(*_):
        stopping["flag"] = True

    dump_stacks_on_signal()
    supervisor = _supervisor_pid()

    def stop() -> bool:
        return stopping["flag"] or (supervisor is not None and not _alive(supervisor))

    rclpy.init(args=argv)
    signal.signal(signal.SIGINT, _stop)    # after rclpy.init (its handler would shut the context down at once)
    signal.signal(signal.SIGTERM, _stop)
    node = rclpy.create_node("lifecycle_manager")
    ex = make_executor("single")
    ex.add_node(node)
    code = 0
    mgr = LifecycleManager(node, ex, a.nodes, stop)
    try:
        try:
            mgr.bring_up(a.start_timeout, a.transition_timeout)
            if stop():
                print(f"{PREFIX} stopped before every node was active", flush=True)
            else:
                print(f"{PREFIX} all active: {[mgr.fq[n] for n in a.nodes]}", flush=True)
        except TransitionError as exc:
            print(f"{PREFIX} error: {exc}", flush=True)
            code = exc.code
        if code == 0 and not a.once:
            while not stop():
                ex.spin_once(timeout_sec=0.1)
            mgr.stop = lambda: False   # the deactivation's own waits are bounded, not cut short
            for err in mgr.bring_down(STOP_TRANSITION_TIMEOUT):
                print(f"{PREFIX} error: {err}", flush=True)
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
