"""
Hand the graph's messages from node to node inside one process, with no middleware.

rclpy has no intra-process communication (rclcpp's `use_intra_process_comms`), so every message
between two nodes of one process goes through Fast DDS: serialised, queued, taken and dispatched
by the executor. In the one-process runner's isolated graph nobody outside the process can
subscribe (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF), so that trip buys nothing, and it is a large part
of a step (`python -m arm_ftc.benchmark.split` measures it: the middleware's floor). `connect`
replaces it: each graph publisher hands its CDR bytes to the callbacks of the raw subscriptions
on the same resolved topic name, the same bytes DDS would deliver, so the nodes run the same code
on the same input and the bag is the same, byte for byte (tested).

Delivery keeps what the executor gave the nodes: callbacks run from the executor, never inside
the publish that sent their message (a node is never re-entered mid-callback), one at a time, in
publication order (as KEEP_ALL reliable delivery per topic, and FIFO across topics as the
EventsExecutor dispatches one process's events). A zero-period timer, armed when a message is
queued, delivers up to BATCH messages and re-arms itself while more are queued, so the executor
still runs the nodes' timers (watchdogs, the free-running plant's ticks) and a halted plant
stops the run within a batch.

A node with use_sim_time gets /clock from the bus too, so that its ROS clock follows the plant
as over DDS, where rclpy's TimeSource subscribes to it.
"""
from collections import Counter, defaultdict, deque

from arm_ftc import topics
from arm_ftc.messages import clock_ns
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.time import Time

BATCH = 512  # messages delivered per timer callback: about 85 lockstep steps of 6 deliveries


class InProcessBus:
    """The queue and subscriber table of one process's in-process graph."""

    def __init__(self, host):
        """`host`: the node whose timer delivers (any node of the graph; it lives as long)."""
        self.queue = deque()
        self.subscribers = defaultdict(list)  # resolved topic name -> callbacks taking the bytes
        self.publishers = Counter()  # resolved topic name -> graph publishers on it
        self.readers = defaultdict(set)  # resolved topic name -> names of the nodes reading it
        self.clocks = Counter()  # resolved topic name -> ROS clocks it sets (use_sim_time)
        self._quiet = True  # neither armed nor delivering: a send arms the timer
        # A steady clock of its own: the EventsExecutor evaluates the timers of one clock
        # together, and sharing one with the free-running plant's ticks delayed the deliveries
        # behind them (the controller then skipped most steps).
        self._timer = host.create_timer(0.0, self._deliver,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._timer.cancel()

    def counts(self, name):
        """Return (publishers, subscribers) on a resolved topic name, for the plant's check."""
        return self.publishers[name], len(self.subscribers.get(name, ())) - self.clocks[name]

    def sender(self, name, taps=()):
        """
        Return the function a publisher of `name` calls with each message's bytes.

        It hands the bytes to `taps` (the recorder's intake), then queues one delivery per
        subscriber. Call this once every node is connected: it binds the subscribers there are.
        """
        callbacks, taps = tuple(self.subscribers[name]), tuple(taps)
        append = self.queue.append

        def send(data):
            for tap in taps:
                tap(data)
            for callback in callbacks:
                append((callback, data))
            if self._quiet:
                self._arm()
        return send

    def _arm(self):
        self._quiet = False
        self._timer.reset()

    def deliver_all(self):
        """
        Deliver until nothing is queued, here and now, with no executor.

        `python -m arm_ftc.benchmark.split --direct` times the nodes alone this way.
        """
        while self.queue:
            self._deliver()

    def _deliver(self):
        self._timer.cancel()
        self._quiet = False  # delivering: what the callbacks send is queued behind
        queue = self.queue
        popleft = queue.popleft
        try:
            for _ in range(BATCH):
                if not queue:
                    break
                callback, data = popleft()
                callback(data)
        finally:
            self._quiet = True
        if queue:
            self._arm()


def connect(nodes):
    """
    Wire the GraphNodes `nodes` (all of one process, built but not yet spun) to each other.

    Their graph subscriptions leave DDS for the bus, and their graph publishers publish to the
    bus only. Nodes outside `nodes` then neither hear the graph nor reach it, so the runner does
    this only for an isolated graph with no other nodes.
    """
    nodes = list(nodes)
    bus = InProcessBus(nodes[0])
    for node in nodes:
        clock = node.get_clock()
        if clock.ros_time_is_active:
            name = node.resolve_topic_name(topics.CLOCK.name)
            bus.clocks[name] += 1
            bus.subscribers[name].append(
                lambda data, clock=clock: clock.set_ros_time_override(
                    Time(nanoseconds=clock_ns(data), clock_type=ClockType.ROS_TIME)))
        for subscription, callback in node.graph_subscriptions:
            bus.subscribers[subscription.topic_name].append(callback)
            bus.readers[subscription.topic_name].add(node.get_name())
            node.destroy_subscription(subscription)
        node.graph_subscriptions = []
        for publisher in node.graph_publishers:
            bus.publishers[publisher.publisher.topic_name] += 1
    for node in nodes:
        node.bus = bus
        for publisher in node.graph_publishers:
            name = publisher.publisher.topic_name
            if name in bus.subscribers:  # not the recorder-only topics
                # one receiver, which hands the recorder its copy first (GraphPublisher.send)
                publisher.taps[:] = [bus.sender(name, publisher.taps)]
            publisher.dds = False
    return bus
