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
  somewhere inside a callback.
"""
from contextlib import contextmanager
import signal
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future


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
    Note SIGINT and SIGTERM in the yielded list instead of raising, while the block runs.

    Only in the main thread: elsewhere signals cannot be caught and the list stays empty.
    """
    received = []

    def note(signum, _frame):
        # Raising here would unwind through the executor's C++ frames.
        received.append(signal.Signals(signum).name)

    saved = {}
    if threading.current_thread() is threading.main_thread():
        saved = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def spin_until(spinner, finished, interrupted, halt=None, every_second=None, period=0.1):
    """
    Spin until the future `finished` completes or a signal lands in `interrupted`.

    `finished` is set from a callback when the nodes are done or fault; after a signal `halt`
    is called once. `every_second` runs in the main thread about once a second and once at the
    end (progress output).
    """
    failure = []
    stop = threading.Event()

    def spin():
        try:
            while not finished.done() and not stop.is_set():
                spinner.spin_until_future_complete(finished, timeout_sec=period)
        except BaseException as error:  # handed to the main thread below
            failure.append(error)

    worker = threading.Thread(target=spin, name='arm_ftc_spin', daemon=True)
    worker.start()
    shown = time.monotonic()
    while worker.is_alive():
        worker.join(period)
        if interrupted and not stop.is_set():
            if halt is not None:
                halt()
            stop.set()
        if every_second is not None and time.monotonic() - shown >= 1.0:
            every_second()
            shown = time.monotonic()
    if every_second is not None:
        every_second()
    if failure:
        raise failure[0]


def drain(spinner, node, halt=None, quiet=0.05, limit=2.0):
    """
    Keep `node` answering the messages in flight after a run stopped.

    The step under way then completes and reaches the recorder before its bag closes: a stopped
    run loses none of the steps it made. With the plant halted the graph falls idle and each
    timed spin returns; draining ends when a spin of `quiet` s brought the node (its
    `progress()`) nothing new.
    """
    if halt is not None:
        halt()
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        before = node.progress()
        spin_for(spinner, node, quiet)
        if node.progress() == before:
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
