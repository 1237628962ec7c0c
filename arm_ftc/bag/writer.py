"""Write rosbag2 bags (ROS 2 Jazzy, MCAP storage) through mcap's Writer.

A bag is a directory <dir> holding <basename(dir)>_0.mcap and metadata.yaml, as rosbag2's
SequentialWriter leaves it. The MCAP file holds what rosbag2_storage_mcap writes (profile
'ros2', a ros2msg schema per type, a cdr channel per topic with its offered_qos_profiles and
topic_type_hash, the 'rosbag2' metadata record at open and at close) and, unlike rosbag2, zstd
chunks with CRCs. Nothing in it comes from the wall clock: the same calls give the same bytes.

One damaged chunk loses that chunk only. mcap's Writer puts a topic's schema and channel into
the chunk open when the topic is added, so a file without its summary (a killed recording) would
hold them in its first chunk alone. Its public API cannot repeat them in later chunks, so before
the first message after new topics the writer adds the attachment CATALOG, a small MCAP file
(mcap's Writer again) of every schema and channel. Attachments carry a CRC, as chunks do;
metadata records do not, so each one added here holds the CRC of its record (CRC_KEY).

BackgroundBagWriter runs a BagWriter in a child process fed with batches of messages, so that
mcap's per-message Python work runs beside the caller's loop rather than on it.
"""
import fcntl
import io
import os
from pathlib import Path
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading

from mcap.writer import __version__ as mcap_version
from mcap.writer import CompressionType, Writer

from .. import __version__
from . import definitions
from .metadata import bag_metadata_node, CRC_KEY, dump, INT64_MAX, metadata_crc, qos_profiles

PROFILE = 'ros2'
LIBRARY = f'arm_ftc.bag/{__version__} mcap-python/{mcap_version}'
CATALOG = 'arm_ftc/channels.mcap'
ROSBAG2_RECORD = 'rosbag2'
CONFIG_RECORD = 'arm_ftc.parameters'  # the run's resolved parameters: {'parameters_yaml': ...}
DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap's C++ default, which rosbag2_storage_mcap keeps
COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
               'none': CompressionType.NONE}
_ROW = struct.Struct('<HQQII')  # a handed-over message: topic, log/publish time, sequence, size
_BATCH = 1 << 16  # bytes of messages handed to the child at once
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])


def _prepare(directory, overwrite):
    """Make the bag directory; return its .mcap and metadata.yaml paths, none of them there."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f'{directory} is not a directory')
    directory.mkdir(parents=True, exist_ok=True)
    paths = directory / f'{directory.resolve().name}_0.mcap', directory / 'metadata.yaml'
    if any(path.exists() for path in paths) and not overwrite:
        raise FileExistsError(f'a bag already exists in {directory}')
    for path in paths:
        path.unlink(missing_ok=True)
    return paths


class _Bag:
    closed = False

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def _check_open(self):
        if self.closed:
            raise ValueError(f'the bag writer of {self.directory} is closed')


class BagWriter(_Bag):
    """A rosbag2 bag being written: topics, metadata records, messages, then close().

    Times are integer nanoseconds; a publish time defaults to the log time. Thread-safe, a
    context manager, close() idempotent. Until close() the file has no summary: a killed
    process leaves what `arm-ftc recover` reads.
    """

    def __init__(self, directory, *, compression='zstd', chunk_size=DEFAULT_CHUNK_SIZE,
                 custom_data=None, ros_distro='jazzy', overwrite=False):
        if (compression or 'none') not in COMPRESSION:
            raise ValueError(f"compression: one of {', '.join(COMPRESSION)}, not {compression!r}")
        self.directory = Path(directory)
        self.mcap_path, self.metadata_path = _prepare(directory, overwrite)
        self._lock = threading.Lock()
        self._custom_data, self._ros_distro = dict(custom_data or {}), ros_distro
        self._schemas = {}   # type -> (schema id, encoding, data)
        self._channels = []  # (topic, message encoding, schema id, metadata), by channel id
        self._topics = {}    # topic -> [channel id, messages, its rosbag2 TopicMetadata]
        self._start, self._duration = INT64_MAX, 0  # SequentialWriter's running min and span
        self._catalog_due = False
        self._file = open(self.mcap_path, 'wb')
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=COMPRESSION[compression or 'none'])
        self._mcap.start(PROFILE, LIBRARY)
        self._write_rosbag2_record()

    def add_topic(self, name, type_name, offered_qos_profiles=None, *,
                  serialization_format='cdr', type_description_hash=None, definition=None,
                  definition_encoding='ros2msg'):
        """Add a topic (again: nothing, if of the same type); return its channel id.

        The definition and the type hash default to those of the installed interface files.
        """
        type_name = definitions.normalize_type_name(type_name)
        with self._lock:
            self._check_open()
            if name in self._topics:
                if self._topics[name][2]['type'] != type_name:
                    raise ValueError(f"topic {name!r} has type {self._topics[name][2]['type']}")
                return self._topics[name][0]
            if type_name not in self._schemas:
                if definition is None:
                    try:
                        definition = definitions.message_definition(type_name)
                    except definitions.DefinitionNotFoundError:  # as rosbag2: left empty
                        definition, definition_encoding = '', 'unknown'
                data = definition.encode('utf-8')
                self._schemas[type_name] = (self._mcap.register_schema(
                    type_name, definition_encoding, data), definition_encoding, data)
            if type_description_hash is None:
                type_description_hash = definitions.type_description_hash(type_name) or ''
            profiles = qos_profiles(offered_qos_profiles)
            self._channels.append((name, serialization_format, self._schemas[type_name][0], {
                'offered_qos_profiles': dump(profiles), 'topic_type_hash': type_description_hash}))
            self._topics[name] = [self._mcap.register_channel(*self._channels[-1]), 0, {
                'name': name, 'type': type_name, 'serialization_format': serialization_format,
                'offered_qos_profiles': profiles, 'type_description_hash': type_description_hash}]
            self._catalog_due = True
            return self._topics[name][0]

    def write(self, topic, data, log_time_ns, publish_time_ns=None, *, sequence=0):
        """Write one serialized message."""
        with self._lock:
            self._add(topic, data, log_time_ns, publish_time_ns, sequence)

    def write_many(self, rows):
        """Write (topic, data, time_ns) rows in order, as write() does; return how many."""
        count = 0
        with self._lock:
            for topic, data, time_ns in rows:
                self._add(topic, data, time_ns, None, 0)
                count += 1
        return count

    def _add(self, topic, data, log_time, publish_time, sequence):
        entry = self._topics.get(topic)
        if entry is None or self.closed:
            self._check_open()
            raise KeyError(f'topic {topic!r} was not added before its first message')
        log_time = int(log_time)
        publish_time, sequence = log_time if publish_time is None else int(publish_time), int(
            sequence)
        if not (0 <= log_time < 2**64 and 0 <= publish_time < 2**64 and 0 <= sequence < 2**32):
            raise ValueError(f'{topic}: MCAP times are non-negative nanoseconds below 2^64, '
                             f'sequences below 2^32: not {log_time}, {publish_time}, {sequence}')
        if self._catalog_due:
            self._write_catalog()
        self._mcap.add_message(entry[0], log_time, data if type(data) is bytes else bytes(data),
                               publish_time, sequence)
        entry[1] += 1
        self._start = min(self._start, log_time)
        self._duration = max(self._duration, log_time - self._start)

    def _write_catalog(self):
        catalog = io.BytesIO()
        writer = Writer(catalog, compression=CompressionType.NONE)
        writer.start(PROFILE, LIBRARY)
        for name, (_, encoding, data) in self._schemas.items():  # ids in the same order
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
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(name, {**data, CRC_KEY: metadata_crc(name, data)})

    def _write_rosbag2_record(self):
        topics = [{**topic, 'message_count': count} for _, count, topic in self._topics.values()]
        self._metadata = bag_metadata_node(self.mcap_path.name, topics, self._start,
                                           self._duration, self._custom_data, self._ros_distro)
        self._mcap.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': dump(self._metadata)})

    def flush(self):
        """Write the chunk in progress (and a due catalog) to the file, with no summary."""
        with self._lock:
            self._check_open()
            if self._catalog_due:
                self._write_catalog()
            self._mcap.flush()

    def close(self):
        """Finish the MCAP file (summary, footer), then write metadata.yaml."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._write_rosbag2_record()
                self._mcap.finish()
            finally:
                self._file.close()
            partial = self.metadata_path.with_name('metadata.yaml.partial')
            partial.write_text(dump({'rosbag2_bagfile_information': self._metadata}), 'utf-8')
            os.replace(partial, self.metadata_path)


class BagWriteError(RuntimeError):
    """The background writer failed (a full disk, say); str() is one line."""


class BackgroundBagWriter(_Bag):
    """A BagWriter in a child process: the same calls, hence the same bag, off the caller's loop.

    Messages go to the child in batches, and the child makes the mcap calls. Its first error (a
    full disk) comes back as BagWriteError from the next write that hands over a batch, or from
    flush() or close(). A child whose parent died writes its open chunk and exits. For one thread.
    """

    def __init__(self, directory, *, overwrite=False, **options):
        self.directory = Path(directory)
        self.mcap_path, self.metadata_path = _prepare(self.directory, overwrite)
        path = os.pathsep.join(filter(None, (_PACKAGE_ROOT, os.environ.get('PYTHONPATH'))))
        self._child = subprocess.Popen(
            [sys.executable, '-c', 'from arm_ftc.bag.writer import serve; serve()'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env={**os.environ, 'PYTHONPATH': path})
        try:
            fcntl.fcntl(self._child.stdin, fcntl.F_SETPIPE_SZ, 1 << 20)  # room for a few batches
        except OSError:
            pass
        self._index, self._rows, self._failed = {}, bytearray(), None  # _index: topic -> number
        self._send('open', str(self.directory), **options)

    def add_topic(self, name, type_name, offered_qos_profiles=None, **options):
        self._check_open()
        self._send('add_topic', name, type_name, qos_profiles(offered_qos_profiles), **options)
        return self._index.setdefault(name, len(self._index)) + 1  # the child's channel id

    def add_metadata(self, name, data):
        self._check_open()
        self._send('add_metadata', name, dict(data))

    def write(self, topic, data, log_time_ns, publish_time_ns=None, *, sequence=0):
        self._pack(topic, data, log_time_ns,
                   log_time_ns if publish_time_ns is None else publish_time_ns, sequence)
        if len(self._rows) >= _BATCH:
            self._hand_over()

    def write_many(self, rows):
        count = 0
        for topic, data, time_ns in rows:
            self._pack(topic, data, time_ns, time_ns, 0)
            count += 1
        if len(self._rows) >= _BATCH:
            self._hand_over()
        return count

    def _pack(self, topic, data, log_time, publish_time, sequence):
        index = self._index.get(topic)
        if index is None or self.closed:
            self._check_open()
            raise KeyError(f'topic {topic!r} was not added before its first message')
        try:
            self._rows += _ROW.pack(index, log_time, publish_time, sequence, len(data))
        except struct.error:
            raise ValueError(f'{topic}: MCAP times are non-negative integer nanoseconds, not '
                             f'{log_time!r}, {publish_time!r} (sequence {sequence!r})') from None
        self._rows += data

    def _hand_over(self):
        if self._rows:
            self._send('rows', bytes(self._rows))
            self._rows.clear()
        if select.select([self._child.stdout], [], [], 0)[0]:
            self._reply()  # the child writes unasked only when it failed: raises

    def _send(self, op, *args, **kwargs):
        if self._failed:
            raise BagWriteError(self._failed)
        try:
            pickle.dump((op, args, kwargs), self._child.stdin, pickle.HIGHEST_PROTOCOL)
            self._child.stdin.flush()
        except OSError:  # the child is gone: its reply says why
            self._reply()

    def _reply(self):
        try:
            status, self._failed = pickle.load(self._child.stdout)
        except (EOFError, OSError, pickle.UnpicklingError):
            status, self._failed = 'error', (f'the writer process of {self.mcap_path} ended '
                                             f'(exit status {self._child.wait()})')
        if status == 'error':
            raise BagWriteError(self._failed)

    def flush(self):
        """Have the child write the chunk in progress to the file."""
        self._check_open()
        self._hand_over()
        self._send('flush')
        self._reply()

    def close(self):
        """Hand over what is left, have the child close the bag, and wait for it."""
        if self.closed:
            return
        self.closed = True
        try:
            self._hand_over()
            self._send('close')
            self._reply()
        finally:
            try:
                self._child.stdin.close()
            except OSError:
                pass
            self._child.wait()


def serve(source=None, sink=None):
    """Be a BackgroundBagWriter's child: take its calls from stdin, reply on stdout."""
    source, sink = source or sys.stdin.buffer, sink or sys.stdout.buffer
    for signum in (signal.SIGINT, signal.SIGTERM):  # the parent ends the bag, or its exit does
        signal.signal(signum, signal.SIG_IGN)
    bag, topics, error = None, [], None

    def reply(status, value=None):
        pickle.dump((status, value), sink)
        sink.flush()

    while True:
        try:
            op, args, kwargs = pickle.load(source)
        except (EOFError, pickle.UnpicklingError):  # the parent died: keep what it handed over
            break
        failed = error is not None
        try:
            if op == 'open' and not failed:
                bag = BagWriter(*args, **kwargs)
            elif op == 'rows' and not failed:
                _write_rows(bag, topics, args[0])
            elif not failed:
                if op == 'add_topic' and args[0] not in topics:
                    topics.append(args[0])
                getattr(bag, op)(*args, **kwargs)
        except Exception as exc:
            where = args[0] if op == 'open' else bag.mcap_path
            error = ' '.join(f"cannot write {where}: {getattr(exc, 'strerror', None) or exc}"
                             .split())
            reply('error', error)
        if op in ('flush', 'close') and (failed or error is None):
            reply('error', error) if error else reply('ok')
        if op == 'close':
            return
    if bag is not None and error is None:
        try:
            bag.flush()
        except Exception:  # nobody is left to tell
            pass


def _write_rows(bag, topics, rows):
    at = 0
    while at < len(rows):
        index, log_time, publish_time, sequence, size = _ROW.unpack_from(rows, at)
        at += _ROW.size + size
        bag.write(topics[index], rows[at - size:at], log_time, publish_time, sequence=sequence)
