"""
The recorder's bag writer, in a process of its own beside the graph's.

The recorder sits on the path of every step in the one-process runner, and adding a message to
the bag is Python work for each message. A BackgroundBagWriter takes the recorder's calls and
hands them, messages in batches of _BATCH (or a write_steps call's many steps at once), over a
pipe to a writer process that makes them on a BagWriter, so that this work runs on another core
instead of between the steps. A sender thread feeds the pipe, so that a writer process that lags
a little (while it starts, or on a busy machine) holds up the thread, not the steps.
"""
import contextlib
import fcntl
import os
from pathlib import Path
import pickle
import queue
import select
import signal
import subprocess
import sys
import threading

from arm_ftc.bag.rosbag2 import qos_profiles
from arm_ftc.bag.writer import Bag, BagWriter, claim, prepare

_BATCH = 1024  # messages handed to the writer process at once
_QUEUED = 8  # batches the caller may get ahead of the pipe before it waits (lost if it dies)


class BagWriteError(RuntimeError):
    """The writer process failed (a full disk, say); str() is one line."""


class BackgroundBagWriter(Bag):
    """
    A BagWriter in a process of its own: the same calls, hence the same bag, byte for byte.

    The writer process's first error (a full disk) comes back as BagWriteError from the next
    write that hands over a batch, or from close(). If the caller dies, what reached the pipe is
    written, up to the open chunk, and the writer process exits.
    """

    def __init__(self, directory, *, overwrite=False, **options):
        self.directory = Path(directory)
        # The writer process inherits the claim on the directory: it holds until both are gone.
        self._lock = claim(self.directory)
        try:
            self.mcap_path, self.metadata_path = prepare(self.directory, overwrite)
            path = os.pathsep.join(filter(None, (str(Path(__file__).resolve().parents[2]),
                                                 os.environ.get('PYTHONPATH'))))
            # In a process group of its own: a terminal's Ctrl-C or hangup, which signals the
            # caller's group, does not reach it; it ends when the caller closes the pipe.
            self._process = subprocess.Popen(
                [sys.executable, '-c', 'from arm_ftc.nodes.writer_process import serve; serve()'],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(self._lock.fileno(),),
                env={**os.environ, 'PYTHONPATH': path}, process_group=0)
        except BaseException:
            self.release()
            raise
        try:
            fcntl.fcntl(self._process.stdin, fcntl.F_SETPIPE_SZ, 1 << 20)  # room for batches
        except OSError:
            pass
        self._channels, self._rows, self._failed = {}, [], None
        self.on_batch = None  # called with (messages, first time, last time) of each hand-over
        self._calls = queue.Queue(_QUEUED)
        self._sender = threading.Thread(target=self._pipe, daemon=True)
        self._sender.start()
        self._send('open', str(self.directory), claimed=True, **options)

    def add_topic(self, name, type_name, offered_qos_profiles=None, **options):
        """Add a topic, as BagWriter.add_topic does; return its channel id."""
        self.check_open()
        self._send('add_topic', name, type_name, qos_profiles(offered_qos_profiles), **options)
        return self._channels.setdefault(name, len(self._channels) + 1)

    def add_metadata(self, name, data):
        """Write a metadata record, as BagWriter.add_metadata does."""
        self.check_open()
        self._send('add_metadata', name, dict(data))

    def derive(self, topic, source, message_of):
        """
        Derive `topic` from `source` in write_steps, as BagWriter.derive does.

        `message_of` is pickled to the writer process, which calls it there: the steps' derived
        messages cost the caller nothing.
        """
        self._check_topic(topic)
        self._send('derive', topic, source, message_of)

    def write(self, topic, data, log_time_ns):
        """Write one serialized message (bytes)."""
        self.write_many([(topic, data, log_time_ns)])

    def write_many(self, rows):
        """Write (topic, bytes, time_ns) rows in order; return how many."""
        rows = list(rows)
        for topic, _, _ in rows:
            self._check_topic(topic)
        self._rows += rows
        if len(self._rows) >= _BATCH:
            self._hand_over()
        return len(rows)

    def write_steps(self, names, columns, first_ns, period_ns):
        """
        Write steps of one message per topic, as BagWriter.write_steps does; return how many.

        They go to the writer process at once, as one batch (after the rows before them): the
        caller hands over many steps a call.
        """
        names, columns = list(names), [list(column) for column in columns]
        for name in names:
            self._check_topic(name)
        steps = min(map(len, columns), default=0)
        messages = steps * len(columns) - sum(column[:steps].count(None) for column in columns)
        if self._rows:
            self._hand_over()
        if messages:
            self._send('write_steps', names, [_packed(column) for column in columns], first_ns,
                       period_ns)
            if self.on_batch is not None:
                self.on_batch(messages, first_ns, first_ns + (steps - 1) * period_ns)
        return messages

    def _check_topic(self, topic):
        if topic not in self._channels or self.closed:
            self.check_open()
            raise KeyError(f'topic {topic!r} was not added before its first message')

    def _hand_over(self):
        if self._rows:
            self._send('write_many', self._rows)
            if self.on_batch is not None:
                self.on_batch(len(self._rows), self._rows[0][2], self._rows[-1][2])
            self._rows = []

    def _send(self, op, *args, **kwargs):
        if self._failed:
            raise BagWriteError(self._failed)
        self._calls.put((op, args, kwargs))

    def _pipe(self):
        """
        Pickle the calls into the pipe: the sender thread waits for the pipe, not the caller.

        It also notes the writer process's failure, which the caller's next call raises: the
        caller makes no system call (which would hand this thread the GIL mid-pickle).
        """
        gone = False
        while (call := self._calls.get()) is not None:
            try:
                if not gone:
                    pickle.dump(call, self._process.stdin, pickle.HIGHEST_PROTOCOL)
                    self._process.stdin.flush()
            except OSError:  # the writer process is gone: its last words will say why
                gone = True
            if self._failed is None and select.select([self._process.stdout], [], [], 0)[0]:
                # the writer process speaks unasked only when it failed
                with contextlib.suppress(BagWriteError):
                    self._reply()

    def _reply(self):
        try:
            status, self._failed = pickle.load(self._process.stdout)
        except (EOFError, OSError, pickle.UnpicklingError):
            status, self._failed = 'error', (f'the writer process of {self.mcap_path} ended '
                                             f'(exit status {self._process.wait()})')
        if status == 'error':
            raise BagWriteError(self._failed)

    def close(self):
        """Hand over what is left, have the writer process close the bag, and wait for it."""
        if self.closed:
            return
        self.closed = True
        try:
            self._hand_over()
            self._send('close')
            self._calls.put(None)
            self._sender.join()
            self._reply()
        finally:
            if self._sender.is_alive():
                self._calls.put(None)
                self._sender.join()
            with contextlib.suppress(OSError):
                self._process.stdin.close()
            self._process.wait()
            self.release()


def _packed(column):
    """
    Return a write_steps column as the pipe carries it: (size, the messages joined), or the list.

    A lockstep column is messages of one size (a topic's layout), and pickling one bytes object
    costs the sender thread a fraction of pickling a list of many; a column with no message
    somewhere (None) or of mixed sizes goes as it is. _unpacked restores the same list.
    """
    if column and None not in column:
        size = len(column[0])
        if size and len(set(map(len, column))) == 1:
            return size, b''.join(column)
    return column


def _unpacked(column):
    """Return the list of messages of a column made by _packed."""
    if isinstance(column, tuple):
        size, joined = column
        return [joined[at:at + size] for at in range(0, len(joined), size)]
    return column


def serve():
    """Be a BackgroundBagWriter's writer process: make its calls, from stdin."""
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # the caller ends the bag
        signal.signal(signum, signal.SIG_IGN)
    bag, error = None, None

    def reply(status, value=None):
        pickle.dump((status, value), sys.stdout.buffer)
        sys.stdout.buffer.flush()

    while True:
        try:
            op, args, kwargs = pickle.load(sys.stdin.buffer)
        except (EOFError, pickle.UnpicklingError):  # the caller died: keep what it handed over
            with contextlib.suppress(Exception):  # nobody is left to tell of a failure
                if bag is not None and error is None:
                    bag.flush()
            return
        try:
            if error is not None:
                pass
            elif op == 'open':
                bag = BagWriter(*args, **kwargs)
            elif op == 'write_steps':
                names, columns, *times = args
                bag.write_steps(names, [_unpacked(column) for column in columns], *times)
            else:
                getattr(bag, op)(*args, **kwargs)
        except Exception as exc:
            where = args[0] if op == 'open' else bag.mcap_path
            error = ' '.join(f"cannot write {where}: {getattr(exc, 'strerror', None) or exc}"
                             .split())
            reply('error', error)  # unasked: the caller raises it at its next hand-over
            if op == 'close':
                return
            continue
        if op == 'close':
            reply(*(('error', error) if error else ('ok',)))
            return
