"""The graph's loss injection (ehm.nodes.faults.LossyPublisher) drops the configured share, seeded."""

from __future__ import annotations

import math

import pytest

from ehm.nodes.faults import LossyPublisher


class _Sink:
    def __init__(self):
        self.got = []

    def publish(self, msg):
        self.got.append(msg)


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5])
def test_drops_the_configured_share_and_passes_the_rest_in_order(fraction):
    n = 20_000
    sink = _Sink()
    pub = LossyPublisher(sink, fraction, seed=3)
    for i in range(n):
        pub.publish(i)
    assert pub.dropped + pub.sent == n and len(sink.got) == pub.sent
    assert sink.got == sorted(sink.got)                       # order kept, nothing duplicated
    # binomial: mean n·p, standard deviation sqrt(n·p·(1-p)); 5 sigma
    sd = math.sqrt(n * fraction * (1.0 - fraction))
    assert abs(pub.dropped - n * fraction) <= 5.0 * sd


def test_same_seed_same_losses():
    a, b = _Sink(), _Sink()
    pa, pb = LossyPublisher(a, 0.1, seed=7), LossyPublisher(b, 0.1, seed=7)
    for i in range(5000):
        pa.publish(i)
        pb.publish(i)
    assert a.got == b.got and pa.dropped > 0
