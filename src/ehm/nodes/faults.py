"""Fault injection of the graph (no ROS import): publishers that lose messages (seeded)."""

from __future__ import annotations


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
