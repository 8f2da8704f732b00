"""Managed (ROS 2 lifecycle) layer nodes: the controller and the actuation node.

A managed node is a :class:`ehm.nodes.adapter.LayerNode` with the lifecycle state machine of
``rclpy.lifecycle`` (services ``<node>/change_state``, ``<node>/get_state``, …, publisher
``<node>/transition_event``). Whether it is *active* is one more stop reason of its layer
(:mod:`ehm.sim.stops`, ``inactive``): not active, the node does what its layer does on an e-stop — the
controller publishes neutral valve commands (its state frozen), the actuation node applies neutral whatever
arrives, and in lockstep the actuation node does not start the run (:class:`ehm.nodes.adapter.StartGate`).

- unconfigured → *configure* → inactive → *activate* → active: the valves are enabled;
- active → *deactivate* → inactive: valves neutral from the next control period on (the rod stops, locked);
- inactive → *cleanup* → unconfigured; *shutdown* and an error end stopped.

The node builds its core objects (controller law, plant) at construction, as before: a bad scenario ends
the process at start with a configuration error (exit code 2), not at configure. With
``node.managed`` False (the default: a node started by hand, a test) the node configures and activates itself
at construction; the runner starts them with ``node.managed`` True and drives the transitions
(:mod:`ehm.nodes.lifecycle_manager`). Publishers stay ordinary publishers: what makes an inactive node safe
is the neutral valve command, not silence (a silent controller would only be presumed dead after
``node.lockstep_timeout`` / ``node.input_timeout``).
"""

from __future__ import annotations

import time

from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

from ehm.nodes.adapter import LayerNode
from ehm.nodes.process import stop_requested
from ehm.sim.stops import MANAGED_LAYERS  # noqa: F401 (public here too)

#: Poll period [s] of a transition made to hang by the fault injection (it ends when the process is stopped).
HANG_POLL = 0.05


class ManagedLayerNode(LayerNode, LifecycleNodeMixin):
    """A layer node with the ROS 2 lifecycle; not active ⇒ stopped (``inactive`` stop reason)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)   # LayerNode → rclpy Node
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        # the subclass is not built yet: the reason is set without the diagnostics publication (1 Hz later)
        self._in_init = True
        if self.options.managed:
            self._set_inactive(True, "unconfigured: waiting for configure → activate")
            self.get_logger().info("managed node: stopped (valves neutral) until configured and activated")
        else:   # started by hand or in a test: active from the start, as a node without lifecycle would be
            self.trigger_configure()
            self.trigger_activate()
        self._in_init = False

    def destroy_node(self):
        """Destroy the node and its lifecycle state machine: rclpy's LifecycleNode leaves the state machine,
        which holds the node handle, alive (seen: later nodes in the same process missed each other's
        /rosout records and ran slower after a few managed nodes had been destroyed)."""
        super().destroy_node()
        sm = getattr(self, "_state_machine", None)
        if sm is not None:
            sm.destroy_when_not_in_use()

    @property
    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state (unconfigured, inactive, active, finalized, or a transition)."""
        return self._state_machine.current_state[1]

    @property
    def active(self) -> bool:
        return self.lifecycle_state == "active"

    def _fault(self, transition: str) -> TransitionCallbackReturn | None:
        """Fault injection (``node.fault_transition``): this transition hangs until the process is asked to
        stop, or fails; None for every other transition."""
        if self.options.fault_transition != transition:
            return None
        log = self.get_logger()
        if self.options.fault_kind == "fail":
            log.error(f"fault injection: the {transition} transition fails")
            return TransitionCallbackReturn.FAILURE
        log.warn(f"fault injection: the {transition} transition hangs until the process is stopped")
        while not stop_requested():
            time.sleep(HANG_POLL)
        return TransitionCallbackReturn.FAILURE

    def _set_inactive(self, engaged: bool, detail: str = "") -> None:
        if getattr(self, "_in_init", False):
            self.safety.stops.set("inactive", engaged, detail)
        else:
            self.safety.set("inactive", engaged, detail)

    def _stopped_because(self, detail: str) -> None:
        self._set_inactive(True, detail)

    # -- transitions (rclpy.lifecycle callbacks) -----------------------------------------------------------
    def _transition(self, transition: str, act) -> TransitionCallbackReturn:
        """A transition callback: its injected fault if there is one, else ``act()`` and SUCCESS."""
        fault = self._fault(transition)
        if fault is not None:
            return fault
        act()
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        def act():
            self._stopped_because("inactive: configured, waiting for activate")
            self.get_logger().info("configured (valves neutral until activated)")
        return self._transition("configure", act)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        def act():
            self._set_inactive(False)
            self.get_logger().info("active: valves enabled")
        return self._transition("activate", act)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("deactivate", lambda: self._stopped_because("deactivated: valves neutral"))

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition("cleanup", lambda: self._stopped_because(
            "unconfigured (cleaned up): waiting for configure → activate"))

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stopped_because("shut down")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stopped_because(f"error in a transition from '{state.label}': unconfigured")
        return TransitionCallbackReturn.SUCCESS
