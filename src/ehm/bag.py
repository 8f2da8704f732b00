"""rosbag2-compatible MCAP bags without rosbag2 (no ROS import).

What a bag written here holds, as ``ros2 bag record -s mcap`` in Jazzy writes it:

- a rosbag2 directory ``<dir>/metadata.yaml`` (version 9) + ``<dir>/<name>_0.mcap`` (profile ``ros2``);
- one MCAP schema per type, encoding ``ros2msg``, whose text is the interface package's installed
  ``share/<pkg>/msg/<Type>.msg`` file followed by every dependency's file (``=`` * 80, ``MSG: pkg/Type``,
  its text; depth first, dependencies in sorted order: rosbag2_cpp's LocalMessageDefinitionSource), so
  comments and units reach the reader exactly as the package has them (:func:`message_definition`);
- one channel per topic, encoding ``cdr``, with the metadata ``offered_qos_profiles`` (a YAML list in
  the version-9 layout) and ``topic_type_hash`` (RIHS01, :func:`type_hash`);
- a metadata record ``rosbag2`` with ``ROS_DISTRO`` and ``serialized_metadata`` (the content of
  metadata.yaml), written when the file is opened and again when it is closed;
- whatever the writer's user adds: attachments (:meth:`BagWriter.add_attachment`), further metadata
  records (:meth:`BagWriter.add_metadata`) and ``custom_data`` of metadata.yaml.

Durations in QoS profiles follow Jazzy: an infinite duration is rmw's ``RMW_DURATION_INFINITE``
(sec 9223372036, nsec 854775807 = INT64_MAX ns), not Foxy's Fast DDS value 2147483647 / 4294967295.

- :func:`typestore` — the rosbags ROS 2 **Jazzy** typestore with the ``ehm_msgs`` types registered from
  the installed ``.msg`` files.
- :class:`BagWriter` — writes such a bag from already-serialised CDR bytes (as taken from raw
  subscriptions). Chunks are small (16 KiB by default) and the file is unbuffered, so a writer killed
  with SIGKILL loses only the last chunk (well under 1 s of data at the rates of ehm); :func:`recover`
  salvages such a truncated bag. A write error (disk full, …) never raises into the caller's loop: the
  writer marks itself failed and drops further messages (``failed``, ``error``).
- :func:`read_messages` — iterate a bag with rosbags' ``AnyReader`` (deserialised messages). A bag of a graph
  run under another namespace than ``/ehm`` (``scripts/run.py --namespace m1``) holds ``/m1/cylinder_states``,
  ``/m1/clock``, ...; the recorder stores the namespace in ``custom_data`` (``ehm.namespace``) and the reader
  gives the topics their default names back (``/ehm/cylinder_states``, ``/clock``), so every analysis and
  replay tool reads such a bag as it is (:func:`bag_namespace`).
- :func:`read_attachments`, :func:`read_metadata_records` — the MCAP's attachments / metadata records.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence

import yaml

from ehm.config import REPO_ROOT

#: ehm_msgs message names (package-relative), in dependency order.
EHM_MSGS = ("CylinderTrajectory", "ValveCommand", "HydraulicState", "ControllerState", "CylinderStateBatch")
#: Default chunk size of the MCAP writer [bytes] (crash safety: at most one chunk is lost).
DEFAULT_CHUNK_SIZE = 16 * 1024
#: The ROS distribution the bags are written for (metadata.yaml ``ros_distro``, MCAP ``ROS_DISTRO``).
ROS_DISTRO = "jazzy"
#: rosbag2 metadata version written (Jazzy's: QoS as a YAML list with lower-case policy names).
METADATA_VERSION = 9
#: Name of the MCAP metadata record rosbag2 writes and reads.
ROSBAG2_RECORD = "rosbag2"
#: rmw's RMW_DURATION_INFINITE in ns (INT64_MAX): how rmw reports, and Jazzy records, "no limit".
DURATION_INFINITE_NS = 2**63 - 1
#: Separator of the concatenated ros2msg schema text (rosbag2 docs/message_definition_encoding.md).
SCHEMA_SEPARATOR = "=" * 80 + "\n"

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
# field types of a .msg text ("pkg/Type" in "pkg/Type[] name"): the expression rosbag2_cpp uses
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


# --- interface files -----------------------------------------------------------------------------------
def _prefixes() -> list[Path]:
    """Install prefixes searched for interface packages: AMENT_PREFIX_PATH, then this interpreter's
    prefix (where the ros-jazzy wheels and scripts/setup.sh put their share/ directories)."""
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out.append(Path(sys.prefix))
    return out


def package_share(package: str) -> Path | None:
    """The installed ``share/<package>`` directory (ament resource index or package.xml), or None."""
    for prefix in _prefixes():
        share = prefix / "share" / package
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).exists() or \
                (share / "package.xml").is_file():
            return share
    return None


def _split_type(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise ValueError(f"message type must be 'pkg/msg/Type' or 'pkg/Type', got {msgtype!r}")


def interface_file(msgtype: str, extension: str = ".msg") -> Path | None:
    """The installed interface file of ``msgtype`` (``.msg``, ``.json`` type description, ...), or None."""
    pkg, ns, name = _split_type(msgtype)
    share = package_share(pkg)
    if share is not None and (share / ns / f"{name}{extension}").is_file():
        return share / ns / f"{name}{extension}"
    return None


def msg_dir() -> Path:
    """Directory with the ``ehm_msgs`` ``.msg`` files: the installed package's (what rclpy publishes) if
    it is installed, else the source tree's."""
    installed = interface_file("ehm_msgs/msg/CylinderTrajectory")
    if installed is not None:
        return installed.parent
    src = REPO_ROOT / "msgs" / "ehm_msgs" / "msg"
    if (src / "CylinderTrajectory.msg").is_file():
        return src
    raise FileNotFoundError(f"ehm_msgs .msg files neither installed (prefixes {[str(p) for p in _prefixes()]}) "
                            f"nor in {src}")


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        typ = m.group(1)
        if typ in _PRIMITIVES:
            continue
        deps.add(typ if "/" in typ else f"{package}/{typ}")
    return sorted(deps)


def _installed_msg_text(msgtype: str) -> str | None:
    f = interface_file(msgtype, ".msg")
    return f.read_text() if f is not None else None


@functools.lru_cache(maxsize=None)
def message_definition(msgtype: str) -> tuple[str, str]:
    """``(encoding, text)`` of the MCAP schema of ``msgtype`` as Jazzy's ``ros2 bag record`` writes it:
    the installed ``.msg`` text of the type, then for each dependency not seen before (depth first,
    in sorted order) a separator line of 80 ``=``, ``MSG: <pkg>/<Type>`` as the field names it, and its
    installed text. Comments and units are kept as the package has them.

    If a file is not installed (a type known only to the typestore), the whole text falls back to the
    rosbags typestore's generated definition (the same types, without comments).
    """
    seen: set[str] = set()

    def full(name: str, depth: int) -> str | None:
        if depth <= 0:
            raise ValueError(f"message definition of {msgtype}: dependencies nested too deep")
        text = _installed_msg_text(name)
        if text is None:
            return None
        out = text
        for dep in _msg_dependencies(text, _split_type(name)[0]):
            if dep in seen:
                continue
            seen.add(dep)
            sub = full(dep, depth - 1)
            if sub is None:
                return None
            out += "\n" + SCHEMA_SEPARATOR + f"MSG: {dep}\n" + sub
        return out

    text = full(msgtype, 50)
    if text is None:
        store = typestore()
        if msgtype not in store.types:
            raise ValueError(f"unknown message type {msgtype!r} (not installed, not in the Jazzy typestore)")
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return "ros2msg", text


@functools.lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """RIHS01 type-description hash of ``msgtype`` as Jazzy computes it: read from the interface
    package's installed type description (``share/<pkg>/msg/<Type>.json``, generated by rosidl at build
    time; the hash rclpy reports for a publisher of the type). Falls back to the rosbags typestore's
    computation (``hash_rihs01``, the same algorithm) for a type without an installed description."""
    f = interface_file(msgtype, ".json")
    if f is not None:
        for entry in json.loads(f.read_text()).get("type_hashes", []):
            if entry.get("type_name") == msgtype:
                return str(entry["hash_string"])
    store = typestore()
    if msgtype not in store.types:
        raise ValueError(f"unknown message type {msgtype!r} (not installed, not in the Jazzy typestore)")
    return store.hash_rihs01(msgtype)


@functools.lru_cache(maxsize=1)
def typestore():
    """The Jazzy typestore with ``ehm_msgs/msg/*`` registered from their ``.msg`` files (cached)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    d = msg_dir()
    for name in EHM_MSGS:
        types.update(get_types_from_msg((d / f"{name}.msg").read_text(), f"ehm_msgs/msg/{name}"))
    store.register(types)
    return store


# --- QoS -------------------------------------------------------------------------------------------------
def duration(ns: int) -> dict:
    """A QoS duration [ns] in rosbag2's layout ``{sec, nsec}``; INT64_MAX (infinite) gives Jazzy's
    ``{sec: 9223372036, nsec: 854775807}``."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"a QoS duration cannot be negative, got {ns} ns")
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile(history: str = "keep_last", depth: int = 10, reliability: str = "reliable",
                durability: str = "volatile", deadline_ns: int = DURATION_INFINITE_NS,
                lifespan_ns: int = DURATION_INFINITE_NS, liveliness: str = "automatic",
                liveliness_lease_duration_ns: int = DURATION_INFINITE_NS,
                avoid_ros_namespace_conventions: bool = False) -> dict:
    """One ``offered_qos_profiles`` entry in the version-9 layout (policy names as rmw spells them:
    ``keep_last``/``keep_all``/``system_default``/``unknown``, ``reliable``/``best_effort``, ``volatile``/
    ``transient_local``, ``automatic``/``manual_by_topic``)."""
    return {"history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
            "deadline": duration(deadline_ns), "lifespan": duration(lifespan_ns), "liveliness": liveliness,
            "liveliness_lease_duration": duration(liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions)}


def default_qos(depth: int = 10, reliability: str = "reliable") -> list[dict]:
    """A keep-last volatile profile list (for bags written without a live graph to ask)."""
    return [qos_profile(depth=depth, reliability=reliability)]


def dump_qos(profiles: Sequence[Mapping]) -> str:
    """The ``offered_qos_profiles`` YAML string of an MCAP channel (a block sequence, as yaml-cpp dumps it)."""
    return yaml.safe_dump([dict(p) for p in profiles], sort_keys=False, default_flow_style=False)


# --- writer ----------------------------------------------------------------------------------------------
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
    type_hash: str
    count: int = 0


@dataclass
class BagWriter:
    """Crash-tolerant rosbag2 (MCAP storage) writer for serialised CDR messages.

    Parameters
    ----------
    path : directory to create (must not exist, or be empty).
    chunk_size : MCAP chunk size [bytes]; smaller loses less data on a crash.
    compression : "zstd" or "none".
    custom_data : initial ``custom_data`` of metadata.yaml (strings); known at open, it is also in the
        rosbag2 record written then, so a bag whose writer was killed still carries it.
    """

    path: Path
    chunk_size: int = DEFAULT_CHUNK_SIZE
    compression: str = "zstd"
    custom_data: dict[str, str] = field(default_factory=dict)
    failed: bool = field(default=False, init=False)
    error: str = field(default="", init=False)

    def __post_init__(self):
        from mcap.writer import CompressionType, Writer

        self.path = Path(self.path)
        comp = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}.get(self.compression)
        if comp is None:
            raise ValueError(f"compression must be 'zstd' or 'none', got {self.compression!r}")
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(f"bag directory exists and is not empty: {self.path}")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.path.name}_0.mcap"
        self._fh = _UnbufferedSink(self.path / self.file_name)
        self._writer = Writer(self._fh, chunk_size=self.chunk_size, compression=comp)
        self._writer.start(profile="ros2", library="ehm")
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._lock = threading.Lock()
        self._t_first: int | None = None
        self._t_last: int | None = None
        self._closed = False
        initial, self.custom_data = dict(self.custom_data), {}
        for k, v in initial.items():
            self.set_custom_data(k, v)
        self.attachments: list[str] = []
        # rosbag2 writes its metadata record when it opens a file and again when it closes it
        self._write_rosbag2_record()

    # -- set-up -----------------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Mapping] | None = None,
                  type_hash_: str | None = None) -> None:
        """Declare ``topic`` of ROS type ``msgtype`` (``pkg/msg/Type``) with the publishers' offered QoS
        profiles ``qos`` (list of :func:`qos_profile` mappings; empty if none was offered, the default)
        and the type hash (default: :func:`type_hash`). Idempotent for the same type."""
        if topic in self._topics:
            if self._topics[topic].msgtype != msgtype:
                raise ValueError(f"topic {topic} already declared as {self._topics[topic].msgtype}")
            return
        if msgtype not in typestore().types and interface_file(msgtype) is None:
            raise ValueError(f"unknown message type {msgtype!r} (not in the Jazzy typestore nor ehm_msgs)")
        encoding, text = message_definition(msgtype)
        digest = type_hash_ or type_hash(msgtype)
        profiles = [dict(p) for p in (qos or ())]
        with self._lock:
            if msgtype not in self._schemas:
                self._schemas[msgtype] = self._writer.register_schema(name=msgtype, encoding=encoding,
                                                                      data=text.encode())
            cid = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
                metadata={"offered_qos_profiles": dump_qos(profiles), "topic_type_hash": digest})
            self._topics[topic] = _Topic(topic, msgtype, cid, profiles, digest)

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of metadata.yaml (and of the rosbag2 record): strings only."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"custom_data holds strings only, got {key!r}: {value!r}")
        self.custom_data[key] = value

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream",
                       log_time_ns: int | None = None) -> None:
        """An MCAP attachment (written at once, so it survives a later crash of the writer)."""
        now = time.time_ns()
        with self._lock:
            self._writer.add_attachment(create_time=now, log_time=now if log_time_ns is None else int(log_time_ns),
                                        name=name, media_type=media_type, data=bytes(data))
            self.attachments.append(name)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record ``name`` (string keys and values)."""
        if name == ROSBAG2_RECORD:
            raise ValueError("the 'rosbag2' metadata record is written by the writer itself")
        with self._lock:
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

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

    def bag_info(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping of what was written so far (version 9)."""
        return bag_info(self.file_name,
                        [(t.name, t.msgtype, t.count, t.qos, t.type_hash) for t in self._topics.values()],
                        self._t_first or 0, self._t_last or 0, self.custom_data)

    def _write_rosbag2_record(self) -> None:
        info = yaml.safe_dump(self.bag_info(), sort_keys=False)
        with self._lock:
            self._writer.add_metadata(ROSBAG2_RECORD, {"ROS_DISTRO": ROS_DISTRO, "serialized_metadata": info})

    def close(self) -> None:
        """Write the final rosbag2 record, finish the MCAP (summary + index) and write ``metadata.yaml``.
        Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self.failed:
                self._write_rosbag2_record()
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
            write_metadata_yaml(self.path, self.bag_info())
        except OSError as exc:
            self.failed = True
            self.error = self.error or f"{type(exc).__name__}: {exc}"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def bag_info(file_name: str, topics: Iterable[tuple[str, str, int, list[dict], str]], t_first: int,
             t_last: int, custom_data: Mapping[str, str] | None = None) -> dict:
    """``rosbag2_bagfile_information`` (version 9) of a single-file MCAP bag; ``topics`` are
    ``(name, type, message count, offered QoS profiles, type hash)``."""
    topics = list(topics)
    total = sum(t[2] for t in topics)
    dur = max(0, t_last - t_first)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": dur},
        "starting_time": {"nanoseconds_since_epoch": t_first},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": [dict(q) for q in qos], "type_description_hash": digest},
             "message_count": count}
            for name, msgtype, count, qos, digest in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": t_first},
                   "duration": {"nanoseconds": dur}, "message_count": total}],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ROS_DISTRO,
    }


def write_metadata_yaml(path: Path, info: Mapping) -> None:
    """Write ``<path>/metadata.yaml`` atomically (``rosbag2_bagfile_information: info``)."""
    tmp = Path(path) / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": dict(info)}, sort_keys=False))
    os.replace(tmp, Path(path) / "metadata.yaml")


# --- readers ---------------------------------------------------------------------------------------------
#: ``custom_data`` key of the namespace the recording graph ran in (its recorder's namespace).
NAMESPACE_KEY = "ehm.namespace"


def bag_namespace(bag: str | Path) -> str:
    """The namespace of the graph a bag recorded (``custom_data`` ``ehm.namespace`` of metadata.yaml; the
    default ``/ehm`` for a bag without it: recorded before namespaces, or by another tool)."""
    from ehm.sim.schedule import DEFAULT_NAMESPACE

    meta = Path(bag) / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text()).get("rosbag2_bagfile_information", {})
        return str((info.get("custom_data") or {}).get(NAMESPACE_KEY) or DEFAULT_NAMESPACE)
    except (OSError, AttributeError, yaml.YAMLError):
        return DEFAULT_NAMESPACE


def read_messages(bag: str | Path, topics: Iterable[str] | None = None,
                  default_names: bool = True) -> Iterator[tuple[str, str, int, object]]:
    """Yield ``(topic, msgtype, timestamp_ns, message)`` in time order with rosbags' AnyReader. With
    ``default_names`` (the default) the topics of a bag recorded under another namespace are named as in
    the default one (``/m1/cylinder_states`` → ``/ehm/cylinder_states``), ``topics`` too; else as recorded."""
    from rosbags.highlevel import AnyReader

    from ehm.sim.schedule import to_default_namespace

    ns = bag_namespace(bag)
    name = (lambda t: to_default_namespace(t, ns)) if default_names else (lambda t: t)   # noqa: E731
    with AnyReader([Path(bag)], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if topics is None or name(c.topic) in set(topics)]
        for conn, t, raw in reader.messages(connections=conns):
            yield name(conn.topic), conn.msgtype, t, reader.deserialize(raw, conn.msgtype)


def mcap_files(bag: str | Path) -> list[Path]:
    """The MCAP file(s) of a bag directory (or ``[bag]`` for an ``.mcap`` file)."""
    p = Path(bag)
    files = sorted(p.glob("*.mcap")) if p.is_dir() else [p]
    if not files or not all(f.is_file() for f in files):
        raise FileNotFoundError(f"no .mcap file in {p}")
    return files


def _records(f: Path, kind: str):
    """The ``"attachment"`` or ``"metadata"`` records of an MCAP file: through the summary index when
    the file is complete, else by streaming the file up to its tear (a recorder killed mid-run)."""
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader
    from mcap.records import Attachment, Metadata
    from mcap.stream_reader import StreamReader

    cls = {"attachment": Attachment, "metadata": Metadata}[kind]
    with open(f, "rb") as fh:
        try:
            reader = SeekingReader(fh)
            if reader.get_summary() is not None:
                return list(reader.iter_attachments() if kind == "attachment" else reader.iter_metadata())
        except (McapError, EOFError, ValueError, OSError, AssertionError):
            pass
        fh.seek(0)
        out = []
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                if isinstance(rec, cls):
                    out.append(rec)
        except (McapError, EOFError, ValueError, OSError, AssertionError):
            pass   # torn tail: keep what was read
        return out


def read_attachments(bag: str | Path) -> dict[str, bytes]:
    """``{name: data}`` of the MCAP attachments of a bag (the last one of a name wins)."""
    out: dict[str, bytes] = {}
    for f in mcap_files(bag):
        for a in _records(f, "attachment"):
            out[a.name] = bytes(a.data)
    return out


def read_metadata_records(bag: str | Path) -> dict[str, dict[str, str]]:
    """``{name: {key: value}}`` of the MCAP metadata records of a bag (the last one of a name wins, as
    rosbag2 reads its own record)."""
    out: dict[str, dict[str, str]] = {}
    for f in mcap_files(bag):
        for m in _records(f, "metadata"):
            out[m.name] = dict(m.metadata)
    return out


def recover(src: str | Path, dst: str | Path) -> dict[str, int]:
    """Salvage a truncated bag (e.g. recorder killed) into a new readable bag directory ``dst``.

    ``src`` is a bag directory or an ``.mcap`` file. The MCAP is read with the non-seeking stream reader
    (which tolerates a missing summary and a torn last chunk); every complete message is rewritten, with
    its channel's QoS profiles and type hash, and so are the attachments, the metadata records and the
    ``custom_data`` of the last rosbag2 record. Returns messages recovered per topic.
    """
    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    files = mcap_files(src)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, list[dict], str | None]] = {}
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
                            qos = yaml.safe_load(qos_text) if qos_text else []
                            channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""), qos or [],
                                                rec.metadata.get("topic_type_hash") or None)
                        elif isinstance(rec, Message) and rec.channel_id in channels:
                            topic, msgtype, qos, digest = channels[rec.channel_id]
                            out.add_topic(topic, msgtype, qos, digest)
                            out.write(topic, rec.log_time, rec.data)
                            counts[topic] = counts.get(topic, 0) + 1
                        elif isinstance(rec, Attachment):
                            out.add_attachment(rec.name, rec.data, rec.media_type, rec.log_time)
                        elif isinstance(rec, Metadata):
                            if rec.name == ROSBAG2_RECORD:
                                info = yaml.safe_load(rec.metadata.get("serialized_metadata", "") or "{}") or {}
                                for k, v in (info.get("custom_data") or {}).items():
                                    out.set_custom_data(str(k), str(v))
                            else:
                                out.add_metadata(rec.name, rec.metadata)
                except (McapError, EOFError, ValueError, OSError, AssertionError):
                    pass  # torn tail: keep everything read so far
        # channels declared before the tear but without a complete message keep their declaration
        for topic, msgtype, qos, digest in channels.values():
            if msgtype and not out.has_topic(topic):
                out.add_topic(topic, msgtype, qos, digest)
    return counts
