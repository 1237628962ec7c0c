"""
The in-process bus the one-process runner wires its nodes with.

It delivers as DDS and the executor would (from the executor, in publication order, never
inside the publish), in batches that leave the executor free for the nodes' timers.
"""
from arm_ftc.nodes import in_process
from arm_ftc.nodes.spinning import make_executor
import pytest
import rclpy
from rclpy.task import Future


@pytest.fixture
def host():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bus_host', context=context)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def spin_until(host, done, kind='events', timeout=10.0):
    """Spin the host until done(), checked every millisecond."""
    executor, _ = make_executor(host.context, kind)
    executor.add_node(host)
    future = Future()
    timer = host.create_timer(0.001, lambda: done() and not future.done()
                              and future.set_result(True))
    executor.spin_until_future_complete(future, timeout_sec=timeout)
    host.destroy_timer(timer)
    executor.shutdown()
    assert future.done(), 'the bus never delivered'


@pytest.mark.parametrize('kind', ['events', 'single'])
def test_every_subscriber_gets_the_bytes_in_publication_order(kind, host):
    bus = in_process.InProcessBus(host)
    got = []
    bus.subscribers['/a'] += [lambda data: got.append(('a1', data)),
                              lambda data: got.append(('a2', data))]
    bus.subscribers['/b'].append(lambda data: got.append(('b', data)))
    send_a, send_b, send_nobody = bus.sender('/a'), bus.sender('/b'), bus.sender('/c')
    assert bus.counts('/a') == (0, 2) and bus.counts('/c') == (0, 0)
    for i in range(3):
        send_a(b'A%d' % i)
        send_b(b'B%d' % i)
        send_nobody(b'lost')
    assert got == []  # nothing runs inside a send
    spin_until(host, lambda: len(got) == 9, kind)
    assert got == [entry for i in range(3) for entry in
                   (('a1', b'A%d' % i), ('a2', b'A%d' % i), ('b', b'B%d' % i))]


def test_a_callback_is_never_entered_from_a_send(host):
    """
    A node's callback that publishes has no other callback (its own included) run inside that.

    The nodes are written for one callback at a time, as an executor calls them.
    """
    bus = in_process.InProcessBus(host)
    depth, deepest, count = [0], [0], [0]

    def ping(data):
        depth[0] += 1
        deepest[0] = max(deepest[0], depth[0])
        count[0] += 1
        if count[0] < 100:
            send(data)
        depth[0] -= 1

    bus.subscribers['/ping'].append(ping)
    send = bus.sender('/ping')
    send(b'x')
    spin_until(host, lambda: count[0] == 100)
    assert deepest[0] == 1


def test_a_message_chain_leaves_the_executor_to_timers_between_batches(host):
    """
    A chain of messages leaves the executor to the nodes' timers between batches.

    A lockstep graph is a chain that never lets the bus's queue run empty; the nodes' timers
    (watchdogs, the free-running plant's ticks) must still fire, and a flag they set (a halt)
    must stop the chain within a batch.
    """
    bus = in_process.InProcessBus(host)
    delivered, halted = [0], []
    cap = 200 * in_process.BATCH  # a bus that never yields ends the test instead of hanging it

    def relay(data):
        delivered[0] += 1
        if not halted and delivered[0] < cap:
            send(data)

    bus.subscribers['/loop'].append(relay)
    send = bus.sender('/loop')
    at_halt = []

    def halt():
        if not halted:
            halted.append(True)
            at_halt.append(delivered[0])

    timer = host.create_timer(0.005, halt)
    send(b'step')
    spin_until(host, lambda: bool(halted) and not bus.queue)
    assert at_halt, 'the timer never fired'
    timer.cancel()
    # the timer fired while the chain ran, between two batches (after the first, on a loaded
    # machine, where a batch outlasts the timer's period)
    assert in_process.BATCH <= at_halt[0] < cap and at_halt[0] % in_process.BATCH == 0, at_halt
    assert delivered[0] - at_halt[0] <= 1  # and stopped at once: one message was in flight
