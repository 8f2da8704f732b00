"""Whether managed nodes of the graph are active, asked through their lifecycle ``get_state`` services by
a node without an executor (the CAN bridge node polls its inputs once per control period).

Why: a real-time run starts its clock when its actuation starts (the setpoint profile, the planner and
the run's duration count from there). The direct actuation node is itself managed and is activated after
the controller, so its run starts with an active controller; the CAN bridge node in its place is not
managed and started its run as soon as the graph's readers were up — measured over CAN (case 1): the
controller was activated 1.2 s after the run's start, when the plan had been moving for 0.4 s, and the
catch-up saturated the valve (11.8 mm peak error, RMS 1.4 mm). With ``node.wait_for_active`` the bridge
starts its run only once these nodes report ``active``.
"""

from __future__ import annotations

from typing import Sequence

from ehm.nodes.safety import fq_name

#: Wall period [s] between two get_state requests to a node that is not active yet.
ASK_PERIOD = 0.1
#: The lifecycle state label of an active node.
ACTIVE = "active"


class ActiveWatch:
    """``all_active(now)``: True once every node of ``names`` (in ``node``'s namespace) answered
    ``active`` to a get_state request; requests go out every :data:`ASK_PERIOD` s of wall time to the
    nodes not active yet whose service is up, answers are taken without an executor. Once all were active
    it stays True (what it gates, the start of a run, happens once; a later deactivation is the managed
    node's own business: its valves go neutral)."""

    def __init__(self, node, names: Sequence[str]):
        from lifecycle_msgs.srv import GetState

        self._request, self._response = GetState.Request, GetState.Response
        self.clients = {n: node.create_client(GetState, f"{fq_name(node, n)}/get_state") for n in names}
        self.active = {n: False for n in names}
        self._next_ask = float("-inf")
        self._done = not self.clients

    def all_active(self, now: float) -> bool:
        """Whether all are active (``now``: wall time [s], for the request period)."""
        if self._done:
            return True
        for name, client in self.clients.items():
            with client.handle:
                while True:
                    header, response = client.handle.take_response(self._response)
                    if header is None:
                        break
                    self.active[name] = response.current_state.label == ACTIVE
        if all(self.active.values()):
            self._done = True
            return True
        if now >= self._next_ask:
            self._next_ask = now + ASK_PERIOD
            for name, client in self.clients.items():
                if not self.active[name] and client.service_is_ready():
                    with client.handle:
                        client.handle.send_request(self._request())
        return False

    def waiting_for(self) -> list[str]:
        return [n for n, a in self.active.items() if not a]
