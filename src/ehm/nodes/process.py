"""Running a node as a process: executor, spin loop with clean shutdown on SIGINT/SIGTERM, and the
supervisor watchdog (a node started by the runner exits when the runner is gone)."""

from __future__ import annotations

import os
import signal
import sys
import time

import rclpy

from ehm.config import ConfigError
from ehm.nodes import SUPERVISOR_ENV
from ehm.stacks import dump_stacks_on_signal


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
#: Longest wait [s], in all, at a node's shutdown for its reliable subscribers (the recorder in particular)
#: to acknowledge what it published. Returns at once when everything is acknowledged; it is the margin
#: for a recorder that is behind on a loaded machine (niced, outside the control chain).
SHUTDOWN_ACK_TIMEOUT = 3.0


#: Set by the signal handler of :func:`run_node` (SIGINT/SIGTERM): a callback that waits (bounded) looks
#: at it so that a stop is not held up by the wait.
_STOP = {"flag": False}


def stop_requested() -> bool:
    """Whether this process was asked to stop (SIGINT/SIGTERM under :func:`run_node`)."""
    return _STOP["flag"]


def flush_publishers(node, timeout: float = SHUTDOWN_ACK_TIMEOUT) -> bool:
    """Wait until every reliable subscriber of every publisher of ``node`` has acknowledged the messages
    published so far, at most ``timeout`` [s] in all; True when all were acknowledged in time. A node that
    ends without this can take with it messages a slow subscriber has not received yet (a short bag)."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    ok = True
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        try:
            ok = bool(pub.wait_for_all_acked(Duration(seconds=left))) and ok
        except Exception:  # noqa: BLE001 - a publisher already destroyed, or the context going down
            ok = False
    return ok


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


def _apply_realtime_profile(node) -> None:
    """The real-time profile the runner handed this process (``EHM_RT_PROFILE``, :mod:`ehm.realtime.profile`),
    after the node's set-up: one warning where the OS does not permit it, the summary as an info line.
    Under SCHED_FIFO the node is spun by the events executor."""
    from ehm.realtime.profile import apply_from_environment

    log = node.get_logger()
    done = apply_from_environment(warn=log.warn, info=log.info)
    if done is not None and done.fifo_priority and getattr(node, "executor_kind", "") == "single":
        # measured (case 1, 2 cores): under SCHED_FIFO the SingleThreadedExecutor's wait kept the actuation
        # and controller processes at 95 % of a CPU each (the kernel's real-time limit), starving the planner
        # (3.5 % of the periods fresh); the EventsExecutor blocks: 98 % fresh, ~50 % of a CPU each
        node.executor_kind = "events"
        log.info("SCHED_FIFO: events executor (the single-threaded one spins under SCHED_FIFO)")


def run_node(factory, argv: list[str] | None = None, executor: str = "single") -> int:
    """Create the node from ``factory()``, spin until shutdown/SIGINT/SIGTERM or ``node.done``, return
    the exit code (``node.exit_code`` if set; 2 for a configuration error)."""
    return run_nodes([factory], argv, executor)


def run_nodes(factories, argv: list[str] | None = None, executor: str = "single") -> int:
    """Create the nodes from ``factories`` (in order) in this process and spin them on one executor, as a
    ROS 2 component container does (:mod:`ehm.nodes.container`): until shutdown/SIGINT/SIGTERM or until a
    node is ``done``; the exit code is the largest ``node.exit_code`` (2 for a configuration error). At most
    one node may bring its own spin loop (``spin_once(executor)``, the real-time actuation node); a polling
    node (the recorder) runs alone. The real-time profile is the process's: applied once, after the set-up
    of every node."""
    rclpy.init(args=argv if argv is not None else sys.argv)
    stop = _STOP
    stop["flag"] = False

    def _stop(*_):
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    # `kill -USR1 <pid>`: every thread's stack on stderr (the node's log): where a node that does not go on
    # waits (the runner asks for this before it kills a node that hung)
    dump_stacks_on_signal()
    nodes = []
    code = 0
    supervisor = _supervisor_pid()
    ex = None
    try:
        try:
            for factory in factories:
                nodes.append(factory())
        except (ConfigError, ValueError) as exc:
            print(f"[ehm] configuration error: {exc}", file=sys.stderr, flush=True)
            return 2
        node = nodes[0]
        _apply_realtime_profile(node)
        poll_period = getattr(node, "poll_period", 0.0) if callable(getattr(node, "poll", None)) else 0.0
        if poll_period and len(nodes) > 1:
            raise ValueError("a polling node (the recorder) runs in a process of its own")
        spinners = [n for n in nodes if callable(getattr(n, "spin_once", None))]
        if len(spinners) > 1:
            raise ValueError("at most one node of a process may bring its own spin loop")
        if not poll_period:
            # one kind for the process: events if any node asks for it (SCHED_FIFO, _apply_realtime_profile)
            kinds = {getattr(n, "executor_kind", executor) for n in nodes}
            ex = make_executor("events" if "events" in kinds else kinds.pop())
            for n in nodes:
                ex.add_node(n)
        spin = spinners[0].spin_once if spinners and ex is not None else None
        last_check = last_ok = time.monotonic()
        monotonic = time.monotonic
        while not stop["flag"] and not any(getattr(n, "done", False) for n in nodes):
            if spin is not None:   # a node with its own spin loop (the real-time actuation node)
                spin(ex)
            elif ex is not None:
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
        code = code or max(int(getattr(n, "exit_code", 0) or 0) for n in nodes)
        if ex is None:
            node.poll()   # what arrived since the last take
        for n in nodes:
            close = getattr(n, "close", None)
            if callable(close):
                close()
        for n in nodes:
            if rclpy.ok() and not flush_publishers(n):
                n.get_logger().warning(f"shutdown: not every subscriber acknowledged within "
                                       f"{SHUTDOWN_ACK_TIMEOUT} s (a recorder may miss the last messages)")
        if ex is not None:
            ex.shutdown(timeout_sec=1.0)
    finally:
        for n in nodes:
            try:
                n.destroy_node()
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        if rclpy.ok():
            rclpy.shutdown()
    return code
