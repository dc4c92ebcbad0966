"""Runs recorded as MCAP: every topic with its ROS 2 schema, the bytes that travel.

:class:`McapRecorder` is a sink (``recorder(topic, t_s, data)``) that writes an MCAP file
of the ``ros2`` profile: each topic a channel of ``cdr`` messages whose schema is the
type's ``ros2msg`` definition (:func:`~mmvs_drake.bridge.topics.schema`), with rosbag2's
channel metadata (``offered_qos_profiles``, ``topic_type_hash``), so Foxglove and
``ros2 bag`` (Jazzy's MCAP storage) open it. Log and publish times are the station's
simulated nanoseconds. The file is written as ``.NAME.partial`` beside it and renamed at
:meth:`McapRecorder.close`: an interrupted run leaves no file that looks complete. The
``mcap`` library writes and reads it; the messages are ``rosbags``' CDR, as on the link.
:func:`read_recording` reads one back.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from mmvs_drake.bridge import codec
from mmvs_drake.bridge.topics import COMMAND_TOPICS, TOPICS, schema, type_hash

#: The MCAP metadata record that holds the run's scenario (YAML) and what made it.
METADATA = "mmvs_drake"
#: The record of the exact simulated times (s, float) of the messages that share their
#: channel's nanosecond, and of every command: channel → JSON ``{ns: [t_s, …]}``. Two
#: steps can start within one nanosecond (a block's event at 8.008 and the plant's at
#: 8.008000000000001, the plant stepping between them), and a step can end a rounding
#: after an event (an ``AdvanceTo`` boundary); a replay tells them apart by these times.
EXACT_TIMES = "mmvs_drake/exact_times"

#: rosbag2's QoS of a recorded topic: reliable, volatile, keep last 10.
QOS_PROFILE = """\
- history: 1
  depth: 10
  reliability: 1
  durability: 2
  deadline: {sec: 9223372036, nsec: 854775807}
  lifespan: {sec: 9223372036, nsec: 854775807}
  liveliness: 1
  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
  avoid_ros_namespace_conventions: false
"""


def check_record_path(path: str | Path, flag: str = "--record") -> Path:
    """The path of a recording to write: not a folder; its folder is created when missing
    (as ``--out``'s is), in the nearest existing folder, which must be writable.

    Raises
    ------
    ValueError
        Naming the flag and the path.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {path}: is a folder; give a file, e.g. run.mcap")
    folder = path.resolve().parent
    existing = next(p for p in (folder, *folder.parents) if p.exists())
    if not existing.is_dir():
        raise ValueError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {path}: the folder {existing} is not writable")
    folder.mkdir(parents=True, exist_ok=True)
    return path


class McapRecorder:
    """A sink that writes what it gets to an MCAP file (see the module docstring).

    Parameters
    ----------
    path : the file.
    names : topic → its name on the link (remapped names; default the map's).
    metadata : the :data:`METADATA` record's entries (e.g. ``{"scenario": yaml}``).
    """

    def __init__(
        self,
        path: str | Path,
        names: dict[str, str] | None = None,
        metadata: dict[str, str] | None = None,
    ):
        self.path = check_record_path(path)
        self.names = names or {name: name for name in TOPICS}
        self._partial = self.path.with_name(f".{self.path.name}.partial")
        self._file = self._partial.open("wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="mmvs_drake (mcap, rosbags)")
        self._writer.add_metadata(METADATA, dict(metadata or {}))
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.bytes: dict[str, int] = {}
        self._last: dict[str, tuple[int, float]] = {}
        self._exact: dict[str, dict[int, list[float]]] = {}

    def _channel(self, name: str, type_name: str) -> int:
        if name not in self._channels:
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    type_name, "ros2msg", schema(type_name).encode()
                )
            self._channels[name] = self._writer.register_channel(
                name,
                "cdr",
                self._schemas[type_name],
                {"offered_qos_profiles": QOS_PROFILE, "topic_type_hash": type_hash(type_name)},
            )
        return self._channels[name]

    def write(self, name: str, type_name: str, t_ns: int, data: bytes) -> None:
        """One message of type ``type_name`` on the channel ``name``, logged at ``t_ns``."""
        channel = self._channel(name, type_name)
        count = self.counts.get(name, 0)
        self._writer.add_message(
            channel, log_time=t_ns, data=data, publish_time=t_ns, sequence=count
        )
        self.counts[name] = count + 1
        self.bytes[name] = self.bytes.get(name, 0) + len(data)

    def __call__(self, topic: str, t_s: float, data: bytes) -> None:
        """The sink: ``topic`` of the map, under its (remapped) name."""
        name, ns = self.names[topic], codec.stamp_ns(t_s)
        last = self._last.get(name)
        exact = self._exact.setdefault(name, {})
        if topic in COMMAND_TOPICS:  # published at a step's end, which may follow an
            exact.setdefault(ns, []).append(float(t_s))  # event by less than a ns
        elif last is not None and last[0] == ns:
            exact.setdefault(ns, [last[1]]).append(float(t_s))
        self._last[name] = (ns, float(t_s))
        self.write(name, TOPICS[topic].type, ns, data)

    def close(self) -> None:
        """Finish the file and give it its name."""
        exact = {name: json.dumps({str(ns): ts for ns, ts in times.items()})
                 for name, times in self._exact.items() if times}  # fmt: skip
        self._writer.add_metadata(EXACT_TIMES, exact)
        self._writer.finish()
        self._file.close()
        os.replace(self._partial, self.path)

    def abort(self) -> None:
        """Drop the file."""
        with contextlib.suppress(Exception):
            self._file.close()
        self._partial.unlink(missing_ok=True)

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


@dataclass
class Recording:
    """An MCAP file read back.

    Attributes
    ----------
    path : the file.
    messages : topic (the map's name) → its messages as (log time ns, CDR bytes), in order.
    types : topic → its schema's type name.
    metadata : the :data:`METADATA` record (empty for a file we did not write).
    exact_times : topic → {ns: exact times (s)} of the :data:`EXACT_TIMES` record.
    """

    path: Path
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    exact_times: dict[str, dict[int, list[float]]] = field(default_factory=dict)

    def exact(self, topic: str) -> list[float | None]:
        """The exact time (s) of each of ``topic``'s messages that shares its nanosecond
        (:data:`EXACT_TIMES`), None for the others."""
        times, seen = self.exact_times.get(topic, {}), {}
        out = []
        for ns, _ in self.messages.get(topic, []):
            k = seen.get(ns, 0)
            seen[ns] = k + 1
            out.append(times[ns][k] if ns in times and k < len(times[ns]) else None)
        return out

    def require(self, topics, why: str) -> None:
        """Raise ``ValueError`` naming the first of ``topics`` the file lacks."""
        for topic in topics:
            if topic not in self.messages:
                have = ", ".join(sorted(self.messages)) or "none"
                raise ValueError(f"{self.path}: no topic {topic} ({why}); it has {have}")


def read_recording(path: str | Path, names: dict[str, str] | None = None) -> Recording:
    """The messages of an MCAP file of CDR messages; a topic named as ``names`` maps it
    (remapped names) is filed under its name in the topic map.

    Raises
    ------
    ValueError
        A missing file, or one that is no MCAP of CDR messages, in one line.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    wire = {name: topic for topic, name in (names or {t: t for t in TOPICS}).items()}
    recording = Recording(path)
    try:
        with path.open("rb") as file:
            reader = make_reader(file)
            for record in reader.iter_metadata():
                if record.name == METADATA:
                    recording.metadata = dict(record.metadata)
                elif record.name == EXACT_TIMES:
                    exact = {wire.get(k, k): json.loads(v) for k, v in record.metadata.items()}
                    recording.exact_times = {
                        topic: {int(ns): ts for ns, ts in times.items()}
                        for topic, times in exact.items()
                    }
            for schema_record, channel, message in reader.iter_messages(log_time_order=False):
                if channel.message_encoding != "cdr":
                    continue
                topic = wire.get(channel.topic, channel.topic)
                recording.messages.setdefault(topic, []).append((message.log_time, message.data))
                recording.types[topic] = schema_record.name if schema_record else ""
    except (OSError, ValueError, McapError) as err:
        raise ValueError(f"{path}: cannot read it as MCAP ({err})") from None
    for items in recording.messages.values():
        items.sort(key=lambda item: item[0])
    return recording


def recording_extension(sink):
    """The ``extend`` hook of :func:`~mmvs_drake.experiments.run.run_scenario` that adds
    the bridge's publishers, writing to ``sink``: the station's sensors and the
    controller's commands, as the station and the control node publish them."""
    from mmvs_drake.bridge.wiring import add_command_recorder, add_sensor_publisher

    def extend(builder, station, controller) -> None:
        info, rendered = station.info, station.scenario.camera.rendered
        add_sensor_publisher(builder, station, info, sink, rendered)
        add_command_recorder(builder, controller, info, sink)

    return extend
