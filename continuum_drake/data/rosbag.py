"""``RosbagWriter``: a rosbag2 recording (a folder of ``metadata.yaml`` and MCAP files, ROS 2
messages in CDR) written as a run goes (docs/data.md).

The recording is split into files of ``split_duration`` (recorded time), as ``ros2 bag record
--max-bag-duration`` splits it. Each file is finished (MCAP footer and index) before the next
starts, and ``metadata.yaml`` is rewritten atomically to list the finished files. A run killed
mid-way therefore leaves a bag that reads: every finished file. ``close`` finishes the last."""

import os
from dataclasses import dataclass
from typing import Optional

import yaml

from continuum_drake.data import cdr, ros_types
from continuum_drake.outputs import write_text_atomic
from continuum_drake.validation import require_instance, require_positive

_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's when there: 30x faster

ROSBAG_VERSION = 9
"""The rosbag2 metadata version written (ROS 2 Jazzy's; rosbags reads 1-9)."""


@dataclass(frozen=True)
class Topic:
    """A topic of a recording: ``name`` ("/joint_states"), ROS ``typename``
    (``ros_types.TYPES``) and ``latched``: offered transient-local, as /robot_description is,
    so a late subscriber still gets its one message."""

    name: str
    typename: str
    latched: bool = False

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.startswith("/") or " " in self.name:
            raise ValueError(f"topic name must be like '/joint_states', got {self.name!r}")
        if self.typename not in ros_types.TYPES:
            raise ValueError(
                f"topic {self.name}: typename must be one of {ros_types.TYPES}, "
                f"got {self.typename!r}"
            )


def _qos(latched: bool) -> list[dict]:
    """rosbag2 version 9's offered QoS profile of a topic (reliable; transient local when
    latched)."""

    def zero():
        return {"sec": 0, "nsec": 0}  # a new one each time: no YAML anchors

    return [
        {
            "history": "keep_last",
            "depth": 1 if latched else 10,
            "reliability": "reliable",
            "durability": "transient_local" if latched else "volatile",
            "deadline": zero(),
            "lifespan": zero(),
            "liveliness": "automatic",
            "liveliness_lease_duration": zero(),
            "avoid_ros_namespace_conventions": False,
        }
    ]


class RosbagWriter:
    """Writes ``topics`` (a list of ``Topic``) to the rosbag2 folder ``directory`` (created;
    it must not exist or be empty), in MCAP files of ``split_duration`` [s] of recorded time.
    ``custom_data`` ({str: str}) goes into the metadata. ``write(topic, message, time_ns)``
    takes a message dictionary (``ros_types``) and its time [ns since the epoch]."""

    def __init__(
        self,
        directory: str,
        topics: list,
        split_duration: float = 1.0,
        custom_data: Optional[dict] = None,
    ) -> None:
        require_instance("directory", directory, str)
        require_positive("split_duration", split_duration)
        if not topics:
            raise ValueError("topics must name at least one Topic")
        for k, topic in enumerate(topics):
            require_instance(f"topics[{k}]", topic, Topic)
        names = [t.name for t in topics]
        if len(set(names)) != len(names):
            raise ValueError(f"topics must have distinct names, got {names}")
        if os.path.exists(directory) and (not os.path.isdir(directory) or os.listdir(directory)):
            raise ValueError(f"directory {directory!r} exists and is not empty: a bag is new")
        os.makedirs(directory, exist_ok=True)
        self.directory, self.topics = directory, {t.name: t for t in topics}
        self.split_ns = int(round(split_duration * 1e9))
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.name = os.path.basename(os.path.normpath(directory))
        self.files: list[dict] = []  # the finished files' metadata
        self.counts = {name: 0 for name in self.topics}  # in finished files
        self._open = None
        self._last_ns = -(2**63)
        self.closed = False
        self._write_metadata()

    # ------------------------------------------------------------------ files
    def _start_file(self, time_ns: int) -> None:
        from mcap.writer import CompressionType, Writer

        path = os.path.join(self.directory, f"{self.name}_{len(self.files)}.mcap")
        stream = open(path, "wb")
        try:
            writer = Writer(stream, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library="continuum_drake")
        except BaseException:
            stream.close()
            raise
        schemas, channels = {}, {}
        for topic in self.topics.values():
            if topic.typename not in schemas:
                definition = ros_types.msgdef(topic.typename)
                schemas[topic.typename] = writer.register_schema(
                    topic.typename, "ros2msg", definition.encode()
                )
            # The channel's metadata as rosbag2 writes it: readers match it with metadata.yaml.
            channels[topic.name] = writer.register_channel(
                topic.name,
                "cdr",
                schemas[topic.typename],
                {
                    "offered_qos_profiles": yaml.dump(
                        _qos(topic.latched), Dumper=_DUMPER, sort_keys=False
                    )
                },
            )
        self._open = {
            "path": path,
            "stream": stream,
            "writer": writer,
            "channels": channels,
            "start": time_ns,
            "end": time_ns,
            "counts": {name: 0 for name in self.topics},
        }

    def _finish_file(self) -> None:
        current, self._open = self._open, None
        try:
            current["writer"].finish()
        finally:
            current["stream"].close()
        count = sum(current["counts"].values())
        for name, n in current["counts"].items():
            self.counts[name] += n
        self.files.append(
            {
                "path": os.path.basename(current["path"]),
                "starting_time": {"nanoseconds_since_epoch": current["start"]},
                "duration": {"nanoseconds": current["end"] - current["start"]},
                "message_count": count,
            }
        )
        self._write_metadata()

    def _write_metadata(self) -> None:
        start = self.files[0]["starting_time"]["nanoseconds_since_epoch"] if self.files else 0
        end = (
            max(
                (f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"])
                for f in self.files
            )
            if self.files
            else 0
        )
        information = {
            "version": ROSBAG_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [f["path"] for f in self.files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in self.files),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic.name,
                        "type": topic.typename,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": _qos(topic.latched),
                        "type_description_hash": ros_types.type_hash(topic.typename),
                    },
                    "message_count": self.counts[topic.name],
                }
                for topic in self.topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": self.files,
            "custom_data": self.custom_data,
            "ros_distro": "jazzy",
        }
        text = yaml.dump(
            {"rosbag2_bagfile_information": information}, Dumper=_DUMPER, sort_keys=False
        )
        write_text_atomic(os.path.join(self.directory, "metadata.yaml"), text)

    # ------------------------------------------------------------------ writing
    def write(self, topic: str, message: dict, time_ns: int) -> None:
        """Write ``message`` on ``topic`` at ``time_ns`` (non-decreasing: ``ValueError``
        otherwise)."""
        if self.closed:
            raise ValueError(f"the bag {self.directory!r} is closed")
        if topic not in self.topics:
            raise ValueError(f"topic must be one of {sorted(self.topics)}, got {topic!r}")
        time_ns = int(time_ns)
        if time_ns < self._last_ns:
            raise ValueError(
                f"time_ns must not decrease within a bag ({time_ns} after {self._last_ns}); "
                "a simulation run again needs a new bag"
            )
        self._last_ns = time_ns
        if self._open is not None and time_ns - self._open["start"] >= self.split_ns:
            self._finish_file()
        if self._open is None:
            self._start_file(time_ns)
        current = self._open
        data = cdr.encode(self.topics[topic].typename, message)
        current["writer"].add_message(
            channel_id=current["channels"][topic],
            log_time=time_ns,
            publish_time=time_ns,
            data=data,
            sequence=current["counts"][topic],
        )
        current["counts"][topic] += 1
        current["end"] = max(current["end"], time_ns)

    def close(self) -> None:
        """Finish the open file and the metadata (idempotent)."""
        if self.closed:
            return
        self.closed = True
        if self._open is not None:
            self._finish_file()

    def __enter__(self) -> "RosbagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["ROSBAG_VERSION", "RosbagWriter", "Topic"]
