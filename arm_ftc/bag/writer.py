"""
Write rosbag2 bags (ROS 2 Jazzy, MCAP storage) through mcap's Writer.

A bag is a directory <dir> with <basename(dir)>_0.mcap and metadata.yaml, as rosbag2 leaves it.
The file holds what rosbag2_storage_mcap writes (profile 'ros2', a ros2msg schema per type, a
cdr channel per topic with its QoS profiles and type hash, the 'rosbag2' metadata record at open
and at close) and zstd chunks with CRCs. Nothing comes from the wall clock: the same calls give
the same bytes.

One damaged chunk loses that chunk only. mcap's Writer puts schemas and channels into the chunk
open when they are added, so a file without its summary (a killed recording) would have them in
its first chunk alone, and the public API cannot repeat them in later chunks. So before the
first message after new topics the writer adds the attachment CATALOG: a small MCAP file of
every schema and channel. Attachments carry a CRC, as chunks do; metadata records do not, so
each one added here holds the CRC of its record under CRC_KEY.
"""
import contextlib
import fcntl
import io
import itertools
import os
from pathlib import Path
import struct

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import __version__ as mcap_version
from mcap.writer import CompressionType, Writer

from . import rosbag2
from .mcap_private import chunk_buffer, chunk_state, finish_chunk
from .rosbag2 import bag_metadata_node, CRC_KEY, dump, INT64_MAX, metadata_crc, qos_profiles
from .. import __version__

PROFILE = 'ros2'
LIBRARY = f'arm_ftc.bag/{__version__} mcap-python/{mcap_version}'
CATALOG = 'arm_ftc/channels.mcap'
ROSBAG2_RECORD = 'rosbag2'
CONFIG_RECORD = 'arm_ftc.parameters'  # the run's resolved parameters: {'parameters_yaml': ...}
TOPICS_RECORD = 'arm_ftc.topics'  # {graph topic name: the name it was recorded under}
REJECTED = '/rejected'  # a message the recorder filed under no step goes to '<topic>/rejected'
DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap's C++ default, which rosbag2_storage_mcap keeps
COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
               'none': CompressionType.NONE}


# a Message record up to its data: opcode, length, channel id, sequence, log and publish time
_MESSAGE = struct.Struct('<BQHIQQ')
_MESSAGE_OPCODE = int(Opcode.MESSAGE)

LOCK_FILE = '.arm_ftc.lock'  # held (flock) by the process that writes the bag: one at a time
RUN_INFO_FILE = 'run_info.yaml'  # the runner's wall-clock figures of the run, beside the bag
REPORT_DIRECTORY = 'report'  # `arm-ftc report`'s figures of the bag, by default


class DirectoryTaken(FileExistsError):
    """Another process is writing a bag into the directory (it holds its lock)."""


def claim(directory):
    """
    Claim the bag directory for this process; return the lock file, to keep open while writing.

    The lock (fcntl.flock on LOCK_FILE, exclusive, not waiting) is the open file's: it ends when
    the file is closed or the process (and every child it was handed to) ends, even by SIGKILL,
    so a killed run leaves no stale claim. A directory already claimed raises DirectoryTaken.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f'{directory} is not a directory')
    directory.mkdir(parents=True, exist_ok=True)
    lock = open(directory / LOCK_FILE, 'a+')
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.seek(0)
        holder = lock.read().strip()
        lock.close()
        raise DirectoryTaken(f'another run{f" (pid {holder})" if holder.isdigit() else ""} is '
                             f'writing a bag into {directory}: wait for it to end, or write '
                             'elsewhere') from None
    except BaseException:
        lock.close()
        raise
    lock.truncate(0)
    lock.write(str(os.getpid()))
    lock.flush()
    return lock


def prepare(directory, overwrite):
    """
    Make the bag directory; return its .mcap and metadata.yaml paths, neither there.

    With `overwrite`, what belongs to the bag there goes: its metadata.yaml, every .mcap file,
    the run's run_info.yaml and the figures `arm-ftc report` drew into report/, so that the
    directory holds one run. Call it once the directory is claimed (claim()).
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f'{directory} is not a directory')
    directory.mkdir(parents=True, exist_ok=True)
    paths = directory / f'{directory.resolve().name}_0.mcap', directory / 'metadata.yaml'
    if any(path.exists() for path in paths) and not overwrite:
        raise FileExistsError(f'a bag already exists in {directory}')
    if overwrite:
        old = [*directory.glob('*.mcap'), directory / RUN_INFO_FILE,
               *(directory / REPORT_DIRECTORY).glob('*.png')]
        for path in old:
            if path.is_file() or path.is_symlink():
                path.unlink()
        with contextlib.suppress(OSError):  # only when nothing else is in it
            (directory / REPORT_DIRECTORY).rmdir()
    for path in paths:
        path.unlink(missing_ok=True)
    return paths


class _MessageIndex(MessageIndex):
    """mcap's MessageIndex, its (time, offset) pairs written with one pack instead of two each."""

    def write(self, stream):
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(struct.pack(f'<{2 * len(self.records)}Q',
                                 *itertools.chain.from_iterable(self.records)))
        stream.finish_record()


def _check(topic, log_time, publish_time, sequence):
    if not (0 <= log_time < 2**64 and 0 <= publish_time < 2**64 and 0 <= sequence < 2**32):
        raise ValueError(f'{topic}: MCAP times are non-negative nanoseconds below 2^64, '
                         f'sequences below 2^32: not {log_time}, {publish_time}, {sequence}')


class Bag:
    """What every bag writer shares: a context manager, closed once."""

    closed = False
    _lock = None  # the claim on the directory (claim()), while this object writes there

    def release(self):
        """Let the bag directory go: another run may claim it."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def check_open(self):
        if self.closed:
            raise ValueError(f'the bag writer of {self.directory} is closed')


class BagWriter(Bag):
    """
    A rosbag2 bag being written: topics, metadata records, messages, then close().

    Times are integer nanoseconds; a publish time defaults to the log time. Until close() the
    file has no summary: a killed process leaves what `arm-ftc recover` reads.
    """

    def __init__(self, directory, *, compression='zstd', chunk_size=DEFAULT_CHUNK_SIZE,
                 custom_data=None, ros_distro='jazzy', overwrite=False, claimed=False):
        if compression not in COMPRESSION:
            raise ValueError(f"compression: one of {', '.join(COMPRESSION)}, not {compression!r}")
        self.directory = Path(directory)
        self._lock = None if claimed else claim(directory)  # `claimed`: by the caller
        try:
            self.mcap_path, self.metadata_path = prepare(directory, overwrite)
        except BaseException:
            self.release()
            raise
        self._custom_data, self._ros_distro = dict(custom_data or {}), ros_distro
        self._schemas = {}   # type -> (schema id, encoding, data)
        self._channels = []  # (topic, message encoding, schema id, metadata), by channel id
        self._topics = {}    # topic -> [channel id, messages, its rosbag2 TopicMetadata]
        self._by_channel = {}  # channel id -> the same list
        self._start, self._duration = INT64_MAX, 0  # SequentialWriter's running min and span
        self._catalog_due = False
        self._derived = []  # (topic, source topic, message_of), of `derive`
        try:
            self._file = open(self.mcap_path, 'wb')
        except BaseException:
            self.release()
            raise
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=COMPRESSION[compression])
        self._mcap.start(PROFILE, LIBRARY)
        self._write_rosbag2_record()

    def add_topic(self, name, type_name, offered_qos_profiles=None, *,
                  serialization_format='cdr', type_description_hash=None, definition=None,
                  definition_encoding='ros2msg'):
        """Add a topic, or nothing for one of the same type; return its channel id."""
        type_name = rosbag2.normalize_type_name(type_name)
        self.check_open()
        if name in self._topics:
            if self._topics[name][2]['type'] != type_name:
                raise ValueError(f"topic {name!r} has type {self._topics[name][2]['type']}")
            return self._topics[name][0]
        if type_name not in self._schemas:
            if definition is None:  # that of the installed interface files
                try:
                    definition = rosbag2.message_definition(type_name)
                except FileNotFoundError:  # as rosbag2 does: left empty
                    definition, definition_encoding = '', 'unknown'
            data = definition.encode('utf-8')
            self._schemas[type_name] = (self._mcap.register_schema(
                type_name, definition_encoding, data), definition_encoding, data)
        if type_description_hash is None:
            type_description_hash = rosbag2.type_description_hash(type_name) or ''
        profiles = qos_profiles(offered_qos_profiles)
        self._channels.append((name, serialization_format, self._schemas[type_name][0], {
            'offered_qos_profiles': dump(profiles), 'topic_type_hash': type_description_hash}))
        self._topics[name] = [self._mcap.register_channel(*self._channels[-1]), 0, {
            'name': name, 'type': type_name, 'serialization_format': serialization_format,
            'offered_qos_profiles': profiles, 'type_description_hash': type_description_hash}]
        self._by_channel[self._topics[name][0]] = self._topics[name]
        self._catalog_due = True
        return self._topics[name][0]

    def write(self, topic, data, log_time_ns, publish_time_ns=None, *, sequence=0):
        """Write one serialized message."""
        channel = self._channel_of(topic)
        log_time, sequence = int(log_time_ns), int(sequence)
        publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
        _check(topic, log_time, publish_time, sequence)
        self._write([(channel, log_time, publish_time, sequence, data)])

    def write_many(self, rows):
        """Write (topic, data, time_ns) rows in order; return how many."""
        channel_of = self._channel_of
        entries = [(channel_of(topic), int(time_ns), int(time_ns), 0, data)
                   for topic, data, time_ns in rows]
        if entries and not (0 <= min(e[1] for e in entries) and
                            max(e[1] for e in entries) < 2**64):
            for channel, time_ns, *_ in entries:
                _check(self._channels[channel - 1][0], time_ns, time_ns, 0)
        self._write(entries)
        return len(entries)

    def write_steps(self, names, columns, first_ns, period_ns):
        """
        Write steps of one message per topic: step k's are (names[i], columns[i][k]), in order.

        All at first_ns + k period_ns; a None in a column is no message. After them, step k's
        message of each derived topic (`derive`) whose source is among `names`. Return how many.
        """
        steps = min(map(len, columns), default=0)
        first_ns, period_ns = int(first_ns), int(period_ns)
        names, columns = list(names), list(columns)
        for topic, source, message_of in self._derived:
            if source in names:
                column = columns[names.index(source)][:steps]
                names.append(topic)
                columns.append([None if data is None else
                                message_of(data, first_ns + k * period_ns)
                                for k, data in enumerate(column)])
        channels = [self._channel_of(name) for name in names]
        if steps:
            _check(names[0], first_ns, first_ns + (steps - 1) * period_ns, 0)
        entries = []
        append = entries.append
        for k, step in enumerate(zip(*columns)):
            time_ns = first_ns + k * period_ns
            for channel, data in zip(channels, step):
                if data is not None:
                    append((channel, time_ns, time_ns, 0, data))
        self._write(entries)
        return len(entries)

    def derive(self, topic, source, message_of):
        """
        Have write_steps add `topic`'s message message_of(source's message, time_ns) to a step.

        In write_steps only, after the step's other messages, in the order of the derive calls;
        None is no message. `topic` must have been added. The recorder's /tf (messages.TfMessages)
        is derived from joint_states so, in the bag writer process (nodes.writer_process).
        """
        self._channel_of(topic)
        self._derived.append((topic, source, message_of))

    def _channel_of(self, topic):
        entry = self._topics.get(topic)
        if entry is None or self.closed:
            self.check_open()
            raise KeyError(f'topic {topic!r} was not added before its first message')
        return entry[0]

    def _write(self, entries):
        """
        Add (channel id, log time, publish time, sequence, data) messages, times checked.

        The same records, chunks and statistics as mcap's Writer.add_message, one message after
        another (test/test_bag.py compares the bytes), made here through the Writer's chunk
        builder (mcap_private): add_message's dozen Python calls a message were most of the
        writer process's time, beside the graph's steps.
        """
        if not entries:
            return
        if self._catalog_due:
            self._write_catalog()
        mcap = self._mcap
        statistics, chunk, limit = chunk_state(mcap)
        counts = statistics.channel_message_counts
        by_topic = self._by_channel
        pack = _MESSAGE.pack
        total, first, last = (statistics.message_count, statistics.message_start_time,
                              statistics.message_end_time)
        buffer, indices = chunk_buffer(chunk), chunk.message_indices
        size, held = chunk.count, chunk.num_messages
        start, end = chunk.message_start_time, chunk.message_end_time
        start_ns, duration = self._start, self._duration
        for channel, log_time, publish_time, sequence, data in entries:
            first = log_time if not total or log_time < first else first
            last = log_time if log_time > last else last
            total += 1
            counts[channel] += 1
            by_topic[channel][1] += 1
            start_ns = log_time if log_time < start_ns else start_ns
            duration = log_time - start_ns if log_time - start_ns > duration else duration
            start = log_time if not held or log_time < start else start
            end = log_time if log_time > end else end
            index = indices.get(channel)
            if not index:
                index = indices[channel] = _MessageIndex(channel_id=channel, records=[])
            index.records.append((log_time, size))
            held += 1
            buffer.write(pack(_MESSAGE_OPCODE, 22 + len(data), channel, sequence, log_time,
                              publish_time))
            buffer.write(data)
            size += 31 + len(data)
            if size > limit:
                chunk.num_messages, chunk.message_start_time, chunk.message_end_time = (
                    held, start, end)
                finish_chunk(mcap)
                buffer, size, held, start, end = chunk_buffer(chunk), chunk.count, 0, 0, 0
        chunk.num_messages, chunk.message_start_time, chunk.message_end_time = held, start, end
        statistics.message_count, statistics.message_start_time = total, first
        statistics.message_end_time = last
        self._start, self._duration = start_ns, duration

    def _write_catalog(self):
        catalog = io.BytesIO()
        writer = Writer(catalog, compression=CompressionType.NONE)
        writer.start(PROFILE, LIBRARY)
        for name, (_, encoding, data) in self._schemas.items():  # the same ids, in order
            writer.register_schema(name, encoding, data)
        for channel in self._channels:
            writer.register_channel(*channel)
        writer.finish()
        self._mcap.add_attachment(0, 0, CATALOG, 'application/x-mcap', catalog.getvalue())
        self._catalog_due = False

    def add_metadata(self, name, data):
        """Write a metadata record of str keys and values, with its CRC under CRC_KEY."""
        data = dict(data)
        if name == ROSBAG2_RECORD:
            raise ValueError(f'the {ROSBAG2_RECORD!r} metadata record is the bag metadata')
        if not all(isinstance(item, str) for pair in data.items() for item in pair):
            raise TypeError(f'metadata record {name!r}: keys and values must be str')
        self.check_open()
        self._mcap.add_metadata(name, {**data, CRC_KEY: metadata_crc(name, data)})

    def _write_rosbag2_record(self):
        topics = [{**topic, 'message_count': count} for _, count, topic in self._topics.values()]
        self._metadata = bag_metadata_node(self.mcap_path.name, topics, self._start,
                                           self._duration, self._custom_data, self._ros_distro)
        self._mcap.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': dump(self._metadata)})

    def flush(self):
        """Write the chunk in progress (and a due catalog) to the file, with no summary."""
        self.check_open()
        if self._catalog_due:
            self._write_catalog()
        self._mcap.flush()

    def close(self):
        """Finish the MCAP file (summary, footer), then write metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        try:
            try:
                self._write_rosbag2_record()
                self._mcap.finish()
            finally:
                self._file.close()
            partial = self.metadata_path.with_name('metadata.yaml.partial')
            partial.write_text(dump({'rosbag2_bagfile_information': self._metadata}), 'utf-8')
            os.replace(partial, self.metadata_path)
        finally:
            self.release()
