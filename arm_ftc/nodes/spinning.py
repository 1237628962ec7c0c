"""
Spin the graph's nodes, alone (`ros2 run arm_ftc <node>`) or together (the runner).

One executor per process, the EventsExecutor where rclpy has it: it dispatches each message as
an event instead of rebuilding a wait set, which is what a lockstep graph does thousands of
times a second (measured in `arm-ftc bench`). Its behaviour differs from the wait-set executors
in ways that shape this module:

- spin_until_future_complete ignores its timeout while events keep flowing, and a main thread
  inside the C++ spin never runs Python signal handlers. So the executor spins in a worker
  thread and the main thread stays in Python, where SIGINT and SIGTERM are noted; on a signal
  the node's `halt` (the plant's: publish no further step) lets the graph fall idle, and only an
  idle EventsExecutor returns from a timed spin.
- rclpy's own signal handlers are off (SignalHandlerOptions.NO at init): a stop must end like a
  finished run, with the recorder's bag closed and indexed, not as a KeyboardInterrupt raised
  somewhere inside a callback. SIGINT, SIGTERM and SIGHUP (the terminal closed) all stop it so.
- One Ctrl-C may come twice: in a terminal it signals the process group, and `ros2 launch`
  forwards SIGINT to each node as well. A signal within SAME_STOP of the first is the same stop;
  only a later one is a second signal (which ends the wait for the step under way).

After a signal the worker winds down: it answers what is in flight (see drain), longer while
the node's step is incomplete, and the main thread watches it. A worker whose spin has not
returned for STOP_BUDGET is stuck inside a callback (a huge computation), and no thread can be
stopped from outside: the caller closes what must be closed from the main thread and ends the
process with `abandon` (the interpreter cannot exit normally around a thread that is inside
the executor).
"""
from contextlib import contextmanager
import ctypes
import faulthandler
import os
import signal
import sys
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future

STOP_BUDGET = 0.6  # s of wall time a spin may take, after a signal, before the worker is stuck
DRAIN_AFTER_SIGNAL = 0.4  # s at most that a signalled node answers what is in flight
# s at most that it goes on while its step is incomplete (node.incomplete()): longer than Fast
# DDS's heartbeat period (3 s), after which a reliable writer sends a lost sample again
COMPLETE_STEP_WAIT = 3.5
# s after the first signal within which another is the same stop, not a second one: launch
# forwards the terminal's SIGINT as soon as its event loop runs, milliseconds later, some
# hundred on a loaded machine; a user's deliberate second Ctrl-C, after seeing the first do
# nothing, comes later. STOP_BUDGET after the first still catches a stuck callback.
SAME_STOP = 1.0
STOP_SIGNALS = tuple(getattr(signal, name) for name in ('SIGINT', 'SIGTERM', 'SIGHUP')
                     if hasattr(signal, name))  # SIGHUP where there is one


class ExecutorStuck(Exception):
    """The executor did not stop after a signal, `signal_name`; `since` says from when."""

    def __init__(self, signal_name, seconds=STOP_BUDGET, since=None):
        super().__init__(f'the executor did not stop within {seconds:g} s of '
                         f'{since or signal_name} (a callback still running, or messages '
                         'still arriving)')
        self.signal_name = signal_name


class Stopping:
    """
    What a worker and the main thread tell each other (in_worker).

    The main thread counts the signals: `seen` of them came, `signals` stops (those within
    SAME_STOP of the first are one); the first at `first_at`, the second stop at `again_at`
    (time.monotonic), its name `second`. The worker notes `beat` each time a spin returns.
    """

    def __init__(self):
        self.signals = self.seen = 0
        self.first_at = self.again_at = self.second = None
        self.beat = time.monotonic()

    def is_set(self):
        """Tell whether a signal came."""
        return self.signals > 0

    def note(self, received, now):
        """Note the signals `received` by `now` (their names, in order)."""
        for name in received[self.seen:]:
            if self.first_at is None:
                self.first_at, self.signals = now, 1
            elif now - self.first_at >= SAME_STOP:
                if self.again_at is None:
                    self.again_at, self.second = now, name
                self.signals += 1
        self.seen = len(received)

    def stuck(self, now, signals):
        """
        Return the ExecutorStuck of a worker overdue at `now`, or None; `signals` by name.

        Overdue is no return from a spin for STOP_BUDGET since the signal, or work that goes on
        past STOP_BUDGET + COMPLETE_STEP_WAIT from the first signal (STOP_BUDGET from another).
        """
        first = signals[0]
        since = max(self.beat, self.first_at)
        if now - since > STOP_BUDGET:
            return ExecutorStuck(first, STOP_BUDGET, None if since == self.first_at else (
                f'its last spin, {since - self.first_at:.1f} s after {first}'))
        if now - self.first_at > STOP_BUDGET + COMPLETE_STEP_WAIT:
            return ExecutorStuck(first, STOP_BUDGET + COMPLETE_STEP_WAIT)
        if self.again_at is not None and now - self.again_at > STOP_BUDGET:
            return ExecutorStuck(first, STOP_BUDGET, f'a second signal, {self.second}')
        return None


def make_executor(context, kind='events'):
    """
    Return (executor, its name) for `context`.

    The executor is the EventsExecutor, or SingleThreadedExecutor when asked for ('single') or
    when this rclpy has none (same results, slower).
    """
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context), 'EventsExecutor'
        except (ImportError, AttributeError):
            pass
    return SingleThreadedExecutor(context=context), 'SingleThreadedExecutor'


@contextmanager
def stop_signals():
    """
    Note STOP_SIGNALS (by name) in the yielded list instead of raising, while the block runs.

    Only in the main thread: elsewhere signals cannot be caught and the list stays empty.
    """
    received = []

    def note(signum, _frame):
        # Raising here would unwind through the executor's C++ frames.
        received.append(signal.Signals(signum).name)

    saved = {}
    if threading.current_thread() is threading.main_thread():
        saved = {s: signal.signal(s, note) for s in STOP_SIGNALS}
    try:
        yield received
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def spin_until(spinner, finished, interrupted, halt=None, every_second=None, period=0.1,
               drain_node=None, drain_at_end=True, quiet=0.05):
    """
    Spin until the future `finished` completes or a signal lands in `interrupted`.

    `finished` is set from a callback when the nodes are done or fault; after a signal `halt`
    is called once. With `drain_node`, the node then answers what is in flight (drain, `quiet`)
    before this returns: after a signal, and after a normal end if `drain_at_end`. Both run in
    the worker thread. `every_second` runs in the main thread about once a second and once at
    the end (progress output). Raises ExecutorStuck if the worker is stuck after a signal
    (in_worker).
    """
    def work(stop):
        while not finished.done() and not stop.is_set():
            spinner.spin_until_future_complete(finished, timeout_sec=period)
            stop.beat = time.monotonic()
        if drain_node is not None and drain_node.context.ok() and (
                drain_at_end or stop.is_set()):
            drain(spinner, drain_node, halt, quiet=quiet, stop=stop)

    in_worker(work, interrupted, halt, every_second)


def in_worker(work, interrupted, halt=None, every_second=None):
    """
    Run `work(stop)` in a worker thread while this thread notes signals in `interrupted`.

    On the first signal `halt` is called. `stop`, a Stopping, counts the signals, and `work`
    notes in it a beat each time a spin returns: ExecutorStuck is raised (the worker is left
    running) when no spin returned for STOP_BUDGET after a signal, or when the work goes on
    STOP_BUDGET + COMPLETE_STEP_WAIT after the first signal, or STOP_BUDGET after a second
    stop (Stopping). An exception of `work` is raised here.
    """
    failure = []
    stop = Stopping()

    def run():
        try:
            work(stop)
        except BaseException as error:  # handed to the main thread below
            failure.append(error)

    worker = threading.Thread(target=run, name='arm_ftc_spin', daemon=True)
    worker.start()
    shown = time.monotonic()
    while worker.is_alive():
        worker.join(0.05)
        if len(interrupted) > stop.seen:
            if not stop.seen and halt is not None:
                halt()
            stop.note(interrupted, time.monotonic())
        if stop.signals and worker.is_alive():
            stuck = stop.stuck(time.monotonic(), interrupted)
            if stuck is not None:
                raise stuck
        if every_second is not None and time.monotonic() - shown >= 1.0:
            every_second()
            shown = time.monotonic()
    if every_second is not None:
        every_second()
    if failure:
        raise failure[0]


def drain(spinner, node, halt=None, quiet=0.05, limit=2.0, stop=None):
    """
    Keep `node` answering the messages in flight after a run stopped.

    The step under way then completes and reaches the recorder before its bag closes: a stopped
    run loses none of the steps it made. With the plant halted the graph falls idle and each
    timed spin returns; draining ends when a spin of `quiet` s brought the node (its
    `progress()`) nothing new. After a signal (`stop` set) it lasts DRAIN_AFTER_SIGNAL from the
    signal at most, but goes on while the node is `incomplete()`, up to COMPLETE_STEP_WAIT: a
    step that a node the machine delayed, or a sample Fast DDS has yet to repair, completes
    in the bag. A second stop (a signal SAME_STOP or more after the first) ends it at once, and
    the node logs that it did.
    """
    if halt is not None:
        halt()
    signals = stop.signals if stop is not None else 0
    start = stop.first_at if signals else time.monotonic()
    while True:
        before = node.progress()
        spin_for(spinner, node, quiet)
        if stop is not None:
            stop.beat = time.monotonic()
            if stop.signals > signals:
                node.get_logger().info(
                    f'a second signal ({stop.second}, '
                    f'{stop.again_at - stop.first_at:.1f} s after the first): not waiting '
                    'for what is still in flight')
                return
        waiting = signals > 0 and node.incomplete()
        if waiting:
            most = COMPLETE_STEP_WAIT
        else:
            most = min(limit, DRAIN_AFTER_SIGNAL) if signals else limit
        if (node.progress() == before and not waiting) or time.monotonic() - start >= most:
            return


def spin_for(spinner, node, seconds):
    """
    Spin `seconds` of wall time, even while messages keep coming.

    The EventsExecutor ignores a spin's timeout while events flow (module docstring), and
    messages from outside the graph (another graph on its topics) may flow without end; a
    future that a timer of `node` completes ends the spin all the same.
    """
    elapsed = Future()
    timer = node.create_timer(seconds, lambda: elapsed.done() or elapsed.set_result(True),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        spinner.spin_until_future_complete(elapsed, timeout_sec=seconds)
    finally:
        node.destroy_timer(timer)


def _flush_standard_streams():
    """Flush stdout and stderr before the process may end without Python's own exit."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass


def abandon(status, line=''):
    """End the process now with `status`, after writing `line` to stderr (see ExecutorStuck)."""
    _flush_standard_streams()
    if line:
        os.write(2, (line.rstrip('\n') + '\n').encode())
    os._exit(status)


@contextmanager
def exit_if_hung(seconds, status):
    """
    End the process with `status` if the block has not ended after `seconds`.

    The block may hang inside a C call that holds the GIL (rcl node fini in Fast DDS), where no
    Python thread or signal handler runs again, so the watchdogs are C threads: faulthandler's
    writes 'Timeout' and the stack of every thread to stderr, which names where it hung, and a
    timer of the C library then calls _exit(status): a run that ended well still exits 0.
    Without such timers (not glibc), faulthandler itself exits, with status 1.
    """
    _flush_standard_streams()
    try:
        cancel = _exit_later(seconds + 0.2, status)  # once the stacks are out
    except (AttributeError, OSError):
        cancel = None
    faulthandler.dump_traceback_later(seconds, exit=cancel is None)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
        if cancel is not None:
            cancel()


class _SigEvent(ctypes.Structure):
    """glibc's struct sigevent (64 bytes), for SIGEV_THREAD: `function(value)` in a new thread."""

    _fields_ = [('value', ctypes.c_void_p), ('signo', ctypes.c_int), ('notify', ctypes.c_int),
                ('function', ctypes.c_void_p), ('attributes', ctypes.c_void_p),
                ('pad', ctypes.c_byte * 32)]


def _exit_later(seconds, status):
    """Have a C library timer thread call _exit(status) after `seconds`; return its cancel."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.timer_create.argtypes = (ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)
    libc.timer_settime.argtypes = (ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                   ctypes.c_void_p)
    libc.timer_delete.argtypes = (ctypes.c_void_p,)
    sigev_thread, clock_monotonic = 2, 1
    event = _SigEvent(value=status, notify=sigev_thread,
                      function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
    timer = ctypes.c_void_p()
    if libc.timer_create(clock_monotonic, ctypes.byref(event), ctypes.byref(timer)):
        raise OSError(ctypes.get_errno(), 'timer_create failed')
    whole = int(seconds)
    when = (ctypes.c_long * 4)(0, 0, whole, int((seconds - whole) * 1e9))  # struct itimerspec
    if libc.timer_settime(timer, 0, when, None):
        libc.timer_delete(timer)
        raise OSError(ctypes.get_errno(), 'timer_settime failed')
    return lambda: libc.timer_delete(timer)
