"""rosbag2-compatible MCAP bags without rosbag2 (no ROS import).

- :func:`typestore` — the rosbags ROS 2 **Jazzy** typestore with the ``ehm_msgs`` types registered from
  their ``.msg`` files.
- :class:`BagWriter` — writes a rosbag2 directory ``<dir>/metadata.yaml`` + ``<dir>/<name>_0.mcap`` from
  already-serialised CDR bytes (as taken from raw subscriptions). Chunks are small (16 KiB by default) and
  the file is unbuffered, so a writer killed with SIGKILL loses only the last chunk (well under 1 s of
  data at the rates of ehm); :func:`recover` salvages such a truncated bag.
  A write error (disk full, …) never raises into the caller's loop: the writer marks itself failed and
  drops further messages (``failed``, ``error``).
- :func:`read_messages` — iterate a bag with rosbags' ``AnyReader`` (deserialised messages).

Bags are readable by rosbags ``AnyReader`` (Jazzy typestore) and by the ``mcap`` reader.
"""

from __future__ import annotations

import functools
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import yaml

from ehm.config import REPO_ROOT

#: ehm_msgs message names (package-relative), in dependency order.
EHM_MSGS = ("CylinderTrajectory", "ValveCommand", "HydraulicState", "ControllerState", "CylinderStateBatch")
#: Default chunk size of the MCAP writer [bytes] (crash safety: at most one chunk is lost).
DEFAULT_CHUNK_SIZE = 16 * 1024
#: Sentinel "infinite" duration used by ROS for unset QoS times.
_QOS_INFINITE = {"sec": 2147483647, "nsec": 4294967295}


def msg_dir() -> Path:
    """Directory with the ``ehm_msgs`` ``.msg`` files (source tree first, then the installed share dir)."""
    candidates = [REPO_ROOT / "msgs" / "ehm_msgs" / "msg"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / "ehm_msgs" / "msg")
    for c in candidates:
        if (c / "CylinderTrajectory.msg").is_file():
            return c
    raise FileNotFoundError(f"ehm_msgs .msg files not found in {[str(c) for c in candidates]}")


@functools.lru_cache(maxsize=1)
def typestore():
    """The Jazzy typestore with ``ehm_msgs/msg/*`` registered (cached)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    d = msg_dir()
    for name in EHM_MSGS:
        types.update(get_types_from_msg((d / f"{name}.msg").read_text(), f"ehm_msgs/msg/{name}"))
    store.register(types)
    return store


def default_qos(depth: int = 10, reliability: str = "reliable") -> list[dict]:
    """An ``offered_qos_profiles`` entry (rosbag2 metadata v9 layout) for a keep-last volatile topic."""
    return [{
        "history": "keep_last", "depth": depth, "reliability": reliability, "durability": "volatile",
        "deadline": dict(_QOS_INFINITE), "lifespan": dict(_QOS_INFINITE), "liveliness": "automatic",
        "liveliness_lease_duration": dict(_QOS_INFINITE), "avoid_ros_namespace_conventions": False,
    }]


class _UnbufferedSink:
    """Write-through file wrapper: every record the MCAP writer emits goes straight to the OS.

    (mcap wraps raw files in an 8 KiB BufferedWriter; this class is not a RawIOBase, so it is used as is.)
    """

    def __init__(self, path: Path):
        self._fh = open(path, "wb", buffering=0)  # noqa: SIM115 (closed in close())
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = self._fh.write(view)
            if n is None or n <= 0:
                raise OSError("short write")
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._fh.close()


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    qos: list[dict]
    count: int = 0


@dataclass
class BagWriter:
    """Crash-tolerant rosbag2 (MCAP storage) writer for serialised CDR messages.

    Parameters
    ----------
    path : directory to create (must not exist, or be empty).
    chunk_size : MCAP chunk size [bytes]; smaller loses less data on a crash.
    compression : "zstd" or "none".
    """

    path: Path
    chunk_size: int = DEFAULT_CHUNK_SIZE
    compression: str = "zstd"
    failed: bool = field(default=False, init=False)
    error: str = field(default="", init=False)

    def __post_init__(self):
        from mcap.writer import CompressionType, Writer

        self.path = Path(self.path)
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(f"bag directory exists and is not empty: {self.path}")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.path.name}_0.mcap"
        self._fh = _UnbufferedSink(self.path / self.file_name)
        comp = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}.get(self.compression)
        if comp is None:
            raise ValueError(f"compression must be 'zstd' or 'none', got {self.compression!r}")
        self._writer = Writer(self._fh, chunk_size=self.chunk_size, compression=comp)
        self._writer.start(profile="ros2", library="ehm")
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._lock = threading.Lock()
        self._t_first: int | None = None
        self._t_last: int | None = None
        self._closed = False

    # -- set-up -----------------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, qos: list[dict] | None = None) -> None:
        """Declare ``topic`` of ROS type ``msgtype`` (``pkg/msg/Type``). Idempotent for the same type."""
        if topic in self._topics:
            if self._topics[topic].msgtype != msgtype:
                raise ValueError(f"topic {topic} already declared as {self._topics[topic].msgtype}")
            return
        store = typestore()
        if msgtype not in store.types:
            raise ValueError(f"unknown message type {msgtype!r} (not in the Jazzy typestore nor ehm_msgs)")
        with self._lock:
            if msgtype not in self._schemas:
                text, _ = store.generate_msgdef(msgtype, ros_version=2)
                self._schemas[msgtype] = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=text.encode())
            qos = qos if qos is not None else default_qos()
            cid = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
                metadata={"offered_qos_profiles": yaml.safe_dump(qos, sort_keys=False)})
            self._topics[topic] = _Topic(topic, msgtype, cid, qos)

    # -- data -------------------------------------------------------------------------------------------
    def write(self, topic: str, timestamp_ns: int, data: bytes) -> bool:
        """Append one serialised message; returns False (and drops it) if the writer has failed/closed."""
        if self.failed or self._closed:
            return False
        t = self._topics.get(topic)
        if t is None:
            raise KeyError(f"topic {topic} was not declared with add_topic()")
        try:
            with self._lock:
                self._writer.add_message(t.channel_id, log_time=int(timestamp_ns), data=bytes(data),
                                         publish_time=int(timestamp_ns), sequence=t.count)
                t.count += 1
                if self._t_first is None or timestamp_ns < self._t_first:
                    self._t_first = int(timestamp_ns)
                if self._t_last is None or timestamp_ns > self._t_last:
                    self._t_last = int(timestamp_ns)
            return True
        except (OSError, ValueError) as exc:  # disk full, closed file, ...
            self.failed = True
            self.error = f"{type(exc).__name__}: {exc}"
            return False

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics.values())

    def close(self) -> None:
        """Finish the MCAP (summary + index) and write ``metadata.yaml``. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            with self._lock:
                self._writer.finish()
        except (OSError, ValueError) as exc:
            self.failed = True
            self.error = self.error or f"{type(exc).__name__}: {exc}"
        finally:
            try:
                self._fh.close()
            except OSError:
                pass
        try:
            write_metadata(self.path, self.file_name,
                           [(t.name, t.msgtype, t.count, t.qos) for t in self._topics.values()],
                           self._t_first or 0, self._t_last or 0)
        except OSError as exc:
            self.failed = True
            self.error = self.error or f"{type(exc).__name__}: {exc}"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_metadata(path: Path, file_name: str, topics: Iterable[tuple[str, str, int, list[dict]]],
                   t_first: int, t_last: int) -> None:
    """Write a rosbag2 ``metadata.yaml`` (version 9) for a single-file MCAP bag."""
    store = typestore()
    topics = list(topics)
    total = sum(t[2] for t in topics)
    duration = max(0, t_last - t_first)
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": t_first},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": qos,
                                "type_description_hash": store.hash_rihs01(msgtype)},
             "message_count": count}
            for name, msgtype, count, qos in topics],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": t_first},
                   "duration": {"nanoseconds": duration}, "message_count": total}],
        "custom_data": {"writer": "ehm"},
        "ros_distro": "jazzy",
    }
    tmp = Path(path) / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    os.replace(tmp, Path(path) / "metadata.yaml")


def read_messages(bag: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, object]]:
    """Yield ``(topic, msgtype, timestamp_ns, message)`` in time order with rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in set(topics)]
        for conn, t, raw in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, t, reader.deserialize(raw, conn.msgtype)


def recover(src: str | Path, dst: str | Path) -> dict[str, int]:
    """Salvage a truncated bag (e.g. recorder killed) into a new readable bag directory ``dst``.

    ``src`` is a bag directory or an ``.mcap`` file. The MCAP is read with the non-seeking stream reader
    (which tolerates a missing summary and a torn last chunk); every complete message is rewritten.
    Returns messages recovered per topic.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    src = Path(src)
    files = sorted(src.glob("*.mcap")) if src.is_dir() else [src]
    if not files:
        raise FileNotFoundError(f"no .mcap file in {src}")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, list[dict]]] = {}
    counts: dict[str, int] = {}
    with BagWriter(Path(dst)) as out:
        for f in files:
            with open(f, "rb") as fh:
                try:
                    for rec in StreamReader(fh, skip_magic=False).records:
                        if isinstance(rec, Schema):
                            schemas[rec.id] = rec.name
                        elif isinstance(rec, Channel):
                            qos_text = rec.metadata.get("offered_qos_profiles", "")
                            qos = yaml.safe_load(qos_text) if qos_text else default_qos()
                            channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""), qos or default_qos())
                        elif isinstance(rec, Message) and rec.channel_id in channels:
                            topic, msgtype, qos = channels[rec.channel_id]
                            out.add_topic(topic, msgtype, qos)
                            out.write(topic, rec.log_time, rec.data)
                            counts[topic] = counts.get(topic, 0) + 1
                except (McapError, EOFError, ValueError, OSError, AssertionError):
                    pass  # torn tail: keep everything read so far
    return counts
