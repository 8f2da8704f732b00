"""Replay of a recorded CAN log (any python-can format: .log, .asc, .blf, ...) into the bridge's decoder.

The frames go through the same acceptance (:class:`ehm.hardware.codec.FrameIntake`: length, checksum,
counter) and the same :class:`ehm.hardware.codec.SensorDecoder` as in the live bridge, so a log recorded
by the bridge gives the samples the bridge produced live (same stamps up to the log format's time
resolution, e.g. 1 µs for .log).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ehm.hardware.codec import FrameCodec, FrameIntake, SensorDecoder, SensorSample
from ehm.hardware.config import CanConfig


def replay_log(path: str | Path, config: CanConfig, head_area: Sequence[float], rod_area: Sequence[float],
               codec: FrameCodec | None = None) -> tuple[list[SensorSample], dict[str, int]]:
    """Samples of every accepted sensor frame of the log, in log order, and the rejection counts
    ({verdict: count}). Frames of other ids (valve commands, heartbeat, foreign traffic) are skipped."""
    import can

    codec = codec or FrameCodec(config)
    decoder = SensorDecoder(codec, head_area, rod_area)
    sensor_frames = codec.sensor_frames()
    intake = FrameIntake(codec, sensor_frames, config.safety.max_lost_frames)
    samples: list[SensorSample] = []
    rejected: dict[str, int] = {}
    with can.LogReader(str(path)) as reader:
        for msg in reader:
            if msg.is_error_frame:
                continue
            frame, verdict = intake.accept(msg, msg.timestamp)
            if frame is None:
                continue
            if verdict != "ok" and not verdict.startswith("lost"):
                rejected[verdict] = rejected.get(verdict, 0) + 1
                continue
            decoder.apply(frame, msg.timestamp)
            samples.append(decoder.sample(frame))
    return samples, rejected
