"""Write rosbag2 bags (MCAP storage) the way ROS 2 Jazzy's ``ros2 bag record -s mcap`` does.

Layout of a bag directory ``<dir>`` (``rosbag2_cpp::writers::SequentialWriter``)::

    <dir>/<basename(dir)>_0.mcap
    <dir>/metadata.yaml

The MCAP file follows ``rosbag2_storage_mcap/src/mcap_storage.cpp`` (ros2/rosbag2, metadata
version 9 as in Jazzy 0.26.x):

* Header profile ``"ros2"``;
* one Schema per message type: name ``pkg/msg/Type``, encoding ``"ros2msg"``, data = the
  concatenated definition text (:mod:`arm_ftc.bag.definitions`);
* one Channel per topic: message encoding = serialization format (``"cdr"``), channel metadata
  ``offered_qos_profiles`` (the YAML dump of the QoS sequence, see
  :func:`arm_ftc.bag.metadata.serialize_qos_profiles`) and ``topic_type_hash``
  (``RIHS01_...``);
* Messages: log time = receive time, publish time = send time (both ns);
* a Metadata record named ``"rosbag2"`` whose key ``serialized_metadata`` holds
  ``YAML::Dump(BagMetadata)`` -- written once when the bag is opened and again on close
  (``SequentialWriter::open`` / ``close`` call ``storage_->update_metadata``);
* chunked, indexed (message indexes, chunk indexes, statistics, summary offsets, repeated
  schemas and channels in the summary).

Deliberate differences from the C++ plugin (all still valid MCAP / rosbag2):

* chunks are compressed: ``zstd`` by default (as rosbag2's ``zstd_fast``/``zstd_small``
  storage presets do; needs the ``zstandard`` module, pinned in requirements.txt), ``lz4``
  (the ``lz4`` module) or ``"none"`` (rosbag2's plain default).  As in rosbag2, this chunk
  compression is internal to the storage plugin, so ``compression_format`` /
  ``compression_mode`` in ``metadata.yaml`` stay ``""``;
* chunk CRCs are written (rosbag2 sets ``noChunkCRC``) -- they let :mod:`.recover` reject a
  damaged chunk;
* the file is fully deterministic: no wall-clock time is stored anywhere (the library string
  is fixed and ``ros_distro`` defaults to ``"jazzy"`` instead of reading ``$ROS_DISTRO``).

Times passed to :meth:`BagWriter.write` are simulation times in integer nanoseconds.
"""

from __future__ import annotations

import os
import threading
import warnings
from pathlib import Path
from typing import Dict, Iterable, Mapping, Optional, Union

from mcap.exceptions import UnsupportedCompressionError
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as _McapWriter
from mcap.writer import __version__ as _MCAP_VERSION

from .. import __version__ as _ARM_FTC_VERSION
from . import definitions
from .metadata import (
    BagInfo,
    QosLike,
    TopicInfo,
    qos_profiles_to_list,
    serialize_qos_profiles,
)

__all__ = ["BagWriter", "DEFAULT_CHUNK_SIZE", "LIBRARY", "PROFILE"]

PROFILE = "ros2"
LIBRARY = f"arm_ftc.bag/{_ARM_FTC_VERSION} mcap-python/{_MCAP_VERSION}"
DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap::DefaultChunkSize, used by rosbag2_storage_mcap
ROSBAG2_METADATA_NAME = "rosbag2"
ROSBAG2_METADATA_KEY = "serialized_metadata"

_COMPRESSION = {
    "lz4": CompressionType.LZ4,
    "zstd": CompressionType.ZSTD,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}


class _Topic:
    __slots__ = ("channel_id", "info")

    def __init__(self, channel_id: int, info: TopicInfo) -> None:
        self.channel_id = channel_id
        self.info = info


class BagWriter:
    """A rosbag2 (Jazzy, MCAP) bag writer.

    Usage::

        with BagWriter("runs/r1") as bag:
            bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos])
            bag.add_metadata("arm_ftc.config", {"config": yaml_text})
            bag.write("/joint_states", cdr_bytes, log_time_ns=t)

    ``offered_qos_profiles`` is a list of rclpy ``QoSProfile`` objects and/or dicts in
    rosbag2's form (``{"history": "keep_last", "depth": 10, "reliability": "reliable", ...}``;
    missing keys take rmw's default profile), a single such profile, or None (empty list).

    The writer is thread-safe, a context manager, and :meth:`close` is idempotent.  Until
    :meth:`close` the file has no summary; :meth:`flush` writes the open chunk so that a
    killed process loses at most what was written after the last flush (see
    :func:`arm_ftc.bag.recover.recover`).
    """

    def __init__(
        self,
        directory: Union[str, os.PathLike],
        *,
        compression: Optional[str] = "zstd",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: Optional[Mapping[str, str]] = None,
        ros_distro: str = "jazzy",
        overwrite: bool = False,
    ) -> None:
        comp_key = (compression or "none").lower()
        if comp_key not in _COMPRESSION:
            raise ValueError(f"compression must be one of lz4, zstd, none; got {compression!r}")
        self.directory = Path(directory)
        base = self.directory.resolve().name
        self.mcap_path = self.directory / f"{base}_0.mcap"
        self.metadata_path = self.directory / "metadata.yaml"
        if self.directory.exists():
            if not self.directory.is_dir():
                raise NotADirectoryError(str(self.directory))
            leftovers = [p for p in (self.mcap_path, self.metadata_path) if p.exists()]
            if leftovers and not overwrite:
                raise FileExistsError(f"bag already exists in {self.directory}")
            for p in leftovers:
                p.unlink()
        else:
            self.directory.mkdir(parents=True)

        self._lock = threading.RLock()
        self._closed = False
        self._topics: Dict[str, _Topic] = {}
        self._schemas: Dict[str, int] = {}
        self._first_message = True
        self._info = BagInfo(
            relative_file_path=self.mcap_path.name,
            custom_data={str(k): str(v) for k, v in (custom_data or {}).items()},
            ros_distro=ros_distro,
        )
        self._stream = open(self.mcap_path, "wb")
        try:
            self._mcap = _McapWriter(
                self._stream,
                chunk_size=int(chunk_size),
                compression=_COMPRESSION[comp_key],
                index_types=IndexType.ALL,
                repeat_channels=True,
                repeat_schemas=True,
                use_chunking=True,
                use_statistics=True,
                use_summary_offsets=True,
                enable_crcs=True,
            )
        except UnsupportedCompressionError as exc:
            self._stream.close()
            self.mcap_path.unlink()
            raise ValueError(
                f"compression {compression!r} needs an extra Python module ({exc}); "
                "use compression='lz4' or 'none'") from exc
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        # SequentialWriter::open(): init_metadata(); storage_->update_metadata(metadata_)
        self._write_rosbag2_record()

    # ------------------------------------------------------------------ context management
    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError("bag writer is closed")

    # ------------------------------------------------------------------------------ topics
    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Union[None, QosLike, Iterable[QosLike]] = None,
        *,
        serialization_format: str = "cdr",
        type_description_hash: Optional[str] = None,
        definition: Optional[str] = None,
        definition_encoding: str = "ros2msg",
    ) -> int:
        """Register a topic (idempotent for the same name); returns its MCAP channel id.

        ``definition``/``type_description_hash`` default to what the installed interface
        files give (:mod:`arm_ftc.bag.definitions`); pass them to copy another bag's values.
        """
        type_name = definitions.normalize_type_name(type_name)
        with self._lock:
            self._check_open()
            if name in self._topics:
                t = self._topics[name]
                if t.info.type != type_name:
                    raise ValueError(f"topic {name!r} already added with type {t.info.type!r}")
                return t.channel_id
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                if definition is None:
                    try:
                        definition = definitions.message_definition(type_name)
                    except definitions.DefinitionNotFoundError:
                        # rosbag2: "Message definition ... not found. ... left empty in bag."
                        warnings.warn(f"message definition for {type_name} not found; "
                                      "schema left empty", RuntimeWarning, stacklevel=2)
                        definition, definition_encoding = "", "unknown"
                schema_id = self._mcap.register_schema(
                    name=type_name, encoding=definition_encoding,
                    data=definition.encode("utf-8"))
                self._schemas[type_name] = schema_id
            if type_description_hash is None:
                type_description_hash = definitions.type_description_hash(type_name) or ""
            profiles = qos_profiles_to_list(offered_qos_profiles)
            channel_id = self._mcap.register_channel(
                topic=name,
                message_encoding=serialization_format,
                schema_id=schema_id,
                metadata={
                    "offered_qos_profiles": serialize_qos_profiles(profiles),
                    "topic_type_hash": type_description_hash,
                },
            )
            info = TopicInfo(name=name, type=type_name,
                             serialization_format=serialization_format,
                             offered_qos_profiles=profiles,
                             type_description_hash=type_description_hash)
            self._topics[name] = _Topic(channel_id, info)
            return channel_id

    @property
    def topics(self) -> Dict[str, str]:
        """topic name -> type name, in the order added."""
        return {n: t.info.type for n, t in self._topics.items()}

    # ---------------------------------------------------------------------------- messages
    def write(
        self,
        topic: str,
        serialized_cdr_bytes: Union[bytes, bytearray, memoryview],
        log_time_ns: int,
        publish_time_ns: Optional[int] = None,
        *,
        sequence: int = 0,
    ) -> None:
        """Write one serialized message; ``publish_time_ns`` defaults to ``log_time_ns``."""
        t = int(log_time_ns)
        p = t if publish_time_ns is None else int(publish_time_ns)
        if t < 0 or p < 0:
            raise ValueError("MCAP timestamps must be non-negative nanoseconds")
        with self._lock:
            self._check_open()
            try:
                entry = self._topics[topic]
            except KeyError:
                raise KeyError(f"Failed to write on topic {topic!r}. "
                               "Call add_topic() before first write.") from None
            self._mcap.add_message(channel_id=entry.channel_id, log_time=t,
                                   data=serialized_cdr_bytes, publish_time=p,
                                   sequence=int(sequence))
            info = self._info
            # SequentialWriter::write(): starting time / duration bookkeeping
            if self._first_message:
                info.starting_time_ns = t
                self._first_message = False
            if t < info.starting_time_ns:
                info.starting_time_ns = t
            d = t - info.starting_time_ns
            if d > info.duration_ns:
                info.duration_ns = d
            entry.info.message_count += 1
            info.message_count += 1

    # ---------------------------------------------------------------------------- metadata
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record (e.g. the run's resolved configuration)."""
        if name == ROSBAG2_METADATA_NAME:
            raise ValueError("the 'rosbag2' metadata record is reserved for the bag metadata")
        for k, v in data.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise TypeError("metadata keys and values must be str "
                                f"(got {type(k).__name__}: {type(v).__name__})")
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(name, dict(data))

    def _write_rosbag2_record(self) -> None:
        self._info.topics = [t.info for t in self._topics.values()]
        self._mcap.add_metadata(ROSBAG2_METADATA_NAME,
                                {ROSBAG2_METADATA_KEY: self._info.serialized_metadata()})

    @property
    def info(self) -> BagInfo:
        """The bag metadata as it stands (what ``metadata.yaml`` will hold on close)."""
        with self._lock:
            self._info.topics = [t.info for t in self._topics.values()]
            return self._info

    # ------------------------------------------------------------------------ flush / close
    def flush(self, fsync: bool = False) -> None:
        """Write the chunk in progress and flush the file (no summary is written)."""
        with self._lock:
            self._check_open()
            self._mcap.flush()
            if fsync:
                os.fsync(self._stream.fileno())

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                # SequentialWriter::close(): finalize_metadata(); storage_->update_metadata()
                self._write_rosbag2_record()
                self._mcap.finish()
            finally:
                self._stream.close()
            text = self._info.metadata_yaml()
            tmp = self.metadata_path.with_name(self.metadata_path.name + ".tmp")
            with open(tmp, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
            os.replace(tmp, self.metadata_path)
