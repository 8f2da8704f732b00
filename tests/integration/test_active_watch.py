"""ehm.nodes.active_watch: a node without an executor (the CAN bridge) learns that a managed node of its
graph is active through that node's lifecycle get_state service. Oracle: the lifecycle state the managed
node is put in — not active while unconfigured or inactive, active after configure → activate; a node
that does not exist is never reported active."""

from __future__ import annotations

import threading
import time

import pytest

from ehm.nodes.active_watch import ActiveWatch
from ehm.nodes.common import make_executor
from ros_helpers import ros_context

pytestmark = pytest.mark.ros
NS = "/active_watch_test"
#: Wall time [s] given to the watch to get an answer that is due (discovery plus a few ASK_PERIODs).
ANSWER_WAIT = 10.0
#: Wall time [s] over which a watch must keep saying "not active" (several request periods).
NOT_ACTIVE_FOR = 0.5


def _poll(watch: ActiveWatch, seconds: float) -> bool:
    """Poll as the bridge does (once per period, no executor) for ``seconds``; True at the first 'active'."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if watch.all_active(time.monotonic()):
            return True
        time.sleep(0.001)
    return False


def test_the_watch_sees_the_managed_node_become_active():
    from rclpy.lifecycle import Node as LifecycleNode
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.node import Node

    with ros_context() as ctx:
        managed = LifecycleNode("controller", namespace=NS, context=ctx)
        bridge = Node("bridge", namespace=NS, context=ctx)
        ex = make_executor("single", context=ctx)
        ex.add_node(managed)          # the managed node serves its services; the bridge has no executor
        stop = threading.Event()

        def spin():
            while not stop.is_set():
                ex.spin_once(timeout_sec=0.01)

        spinner = threading.Thread(target=spin)
        spinner.start()
        try:
            watch = ActiveWatch(bridge, ["controller"])
            missing = ActiveWatch(bridge, ["controller", "no_such_node"])
            assert not _poll(watch, NOT_ACTIVE_FOR)                   # unconfigured
            assert managed.trigger_configure() == TransitionCallbackReturn.SUCCESS
            assert not _poll(watch, NOT_ACTIVE_FOR)                   # inactive
            assert watch.waiting_for() == ["controller"]
            assert managed.trigger_activate() == TransitionCallbackReturn.SUCCESS
            assert _poll(watch, ANSWER_WAIT), "the active node was not reported active"
            assert watch.waiting_for() == [] and watch.all_active(time.monotonic())   # it stays so
            assert not _poll(missing, NOT_ACTIVE_FOR) and missing.waiting_for() == ["no_such_node"]
            assert ActiveWatch(bridge, []).all_active(0.0)            # nothing to wait for
        finally:
            stop.set()
            spinner.join(timeout=5)
            ex.shutdown(timeout_sec=1.0)
            managed.destroy_node()
            bridge.destroy_node()
