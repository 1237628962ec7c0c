"""What every node of the graph shares: parameter declaration, input rejection, faults, main()."""
import os
import re
import signal
import sys
import tempfile
import time

from arm_ftc import topics
from arm_ftc.core.compiled import load_compiler
from arm_ftc.messages import MessageError
from arm_ftc.nodes.rclpy_private import (
    parameter_values,
    raw_publisher,
    RCLError,
    UnknownROSArgsError,
)
from arm_ftc.nodes.spinning import (
    abandon,
    DRAIN_AFTER_SIGNAL,
    ExecutorStuck,
    exit_if_hung,
    make_executor,
    spin_until,
    stop_signals,
)
from arm_ftc.nodes.stamps import check_step
from arm_ftc.parameters import (
    check_known,
    ConfigError,
    GraphParameters,
    make_run_model,
    NODES,
    parameters_of,
    resolve,
    same_value,
    SCHEMA,
    split_ros_arguments,
)
from arm_ftc.paths import ros_environment_problem
from arm_ftc.topics import GRAPH_QOS
from arm_ftc.usage import node_usage
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

PROGRESS_PERIOD = 10.0  # s of wall time between the progress lines of a node run on its own
WAIT_LOG_PERIOD = 5.0  # s of wall time between the lines of a node waiting for its first peers
TEARDOWN_LIMIT = 5.0  # s for destroy_node and rclpy.shutdown once a node run on its own ended
RECORDER = 'recorder'  # the recorder's node name: the reader each lockstep node stays for
# s a first message waits for a reader listed but not matched once the expected ones are: a
# reader whose process died stays listed until its lease ends, and is never matched
LISTED_GRACE = 2.0
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'  # rmw_dds_common's name for a node not yet discovered
# s a node under way waits for a rejected message's publisher to be named (GraphNode.reject):
# rmw_dds_common learns a remote node's name over ros_discovery_info, after its endpoints,
# seconds later on a loaded machine.
STRANGER_SETTLE = 5.0


class GraphNode(Node):
    """
    A node of the arm_ftc graph; `section` names its parameter section in the schema.

    `done` turns true when the node has answered its last step; `fault` holds the reason when
    the node stopped the run (a bad message in lockstep, a peer that never answered).

    Waits, watchdogs, throttled logs and the free-running plant's ticks run on the steady clock
    (`wall_timer`): under use_sim_time the node's ROS clock follows /clock, which only the plant
    advances, so a timer on it would never fire before step 0.
    """

    section = None
    kernels = True  # it steps the core's numba kernels: run_node loads numba before the run

    def __init__(self, name, sections=None, graph=None, **kwargs):
        """Make the node; `graph`, the GraphParameters of its arguments, checks what rcl gave."""
        super().__init__(name, **kwargs)
        self.graph = graph
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.config = declare_and_resolve(self, sections or (self.section,), graph)
        # Derived from the parameters once: the step path reads them thousands of times a second.
        self.steps, self.period_ns = self.config.steps, self.config.period_ns
        # In lockstep every message carries its step's stamp and every input is checked
        # against the step it must be for (nodes.stamps).
        self.lockstep = self.config['lockstep']
        for warning in self.config.warnings:
            self.get_logger().warning(warning)
        # DEBUG lines (`--log-level NODE:=debug`: each step matched, each rejected message, the
        # recorder's batches) are made only when asked for: the step path runs thousands of
        # times a second. The level is read once, here.
        self.debug = self.get_logger().is_enabled_for(LoggingSeverity.DEBUG)
        self._done = False
        self.fault = None
        self.rejected = 0
        self._strangers_said = False  # warned once of another graph on the topics
        self._unsure = {}  # topic: (first rejected error, deadline, extra publisher seen)
        self._unsure_timer = None
        self._strangers_on = set()  # topics another graph was seen publishing on
        self.done_callbacks = []
        self.steps_answered = 0
        self.expecting = None
        self._heard_any = False
        self._since = time.monotonic()
        self._wait_logged = 0.0  # s of waiting for the first peers when that was last logged
        self._resolving = None  # how resolved_names rewrites the topic names (made once)
        self._plant_seen = False
        self._plant_left_at = None  # when the plant was last seen leaving the graph (plant_gone)
        # The run's wall time, one definition for the end line, run_info.yaml and sim: the steady
        # clock (time.monotonic) from the node's first step (the plant's step 0, another node's
        # first input) to the run's end: its last step, a fault, or the signal that stopped it.
        self.started_at = self.ended_at = None
        self.interrupted = ''  # the signal that stopped the node, if one did
        self.stuck = ''  # why the process was abandoned (spinning.ExecutorStuck), if it was
        self.log_run = False  # run on its own (run_node): log the run's start, progress and end
        self.graph_publishers = []
        self.graph_subscriptions = []  # (subscription, callback): what in_process.connect moves
        self.bus = None  # the InProcessBus once in_process.connect wired this node
        # Readers a recorder adds to each topic: one over DDS with wait_for_recorder, none once
        # the recorder takes this node's messages in-process (record_in_process).
        self.recorder_readers = 1 if self.config['wait_for_recorder'] else 0
        # Topics whose last message no graph reader still needs: it was answered (the node got
        # the reply to it), or the run is over when it would be used. At exit only readers from
        # outside the graph (the recorder) are waited for on these.
        self.answered_topics = set()

    @staticmethod
    def preflight(config):
        """Check what `config` needs from outside ROS before ROS starts (run_node)."""

    def progress(self):
        """Return a count that grows with every input the node answered (drain watches it)."""
        return self.steps_answered

    def incomplete(self):
        """
        Tell whether the recorded run may still lack a message of this node (drain waits).

        In lockstep, true while the graph's recorder still reads what the node published: the
        node then goes on answering, so that a step a delayed node holds up still completes,
        and its publishers stay for Fast DDS to repair a sample the recorder lost, until the
        recorder has left, its last step whole (RecorderNode.incomplete). In-process, or with
        no recorder, it is false.
        """
        if not self.lockstep:
            return False
        namespace = self.get_namespace()
        return any(i.node_name == RECORDER and i.node_namespace == namespace
                   for p in self.graph_publishers if p.matched and p.dds
                   for i in self.get_subscriptions_info_by_topic(p.publisher.topic_name))

    def wall_timer(self, period, callback):
        """Create a timer of `period` s of wall time (the steady clock, whatever use_sim_time)."""
        return self.create_timer(period, callback, clock=self.steady_clock)

    def steps_made(self):
        """Return the steps the node has answered (the plant: made), for its figures."""
        return self.steps_answered

    def sim_time_ns(self):
        """Return the simulated time the node's steps reached, or None where it cannot know."""
        return self.steps_made() * self.period_ns

    def skipped_steps(self):
        """Return the steps of its input the node did not answer (free-running), or None."""
        return 0

    def skipped_note(self):
        """Return what the end line says of the skipped steps of a free-running run."""
        skipped = self.skipped_steps()
        return '' if skipped is None else f'skipped steps {skipped}'

    def mark_ended(self):
        """End the run's wall time now (a signal stopped the node), if it began and goes on."""
        if self.ended_at is None and self.started_at is not None:
            self.ended_at = time.monotonic()

    def run_figures(self):
        """Return steps, sim time, wall time and real-time factor of the node's run so far."""
        sim_ns = self.sim_time_ns()
        wall = 0.0
        if self.started_at is not None:
            wall = (self.ended_at or time.monotonic()) - self.started_at
        return {'steps': self.steps_made(),
                'sim_time_s': None if sim_ns is None else round(sim_ns / 1e9, 9),
                'wall_time_s': round(wall, 6),
                'real_time_factor': (round(sim_ns / 1e9 / wall, 4)
                                     if sim_ns is not None and wall > 0 else None)}

    def start_line(self, params_files):
        """Return the INFO line a node run on its own logs at start."""
        cfg = self.config
        mode = ('lockstep' if cfg['lockstep'] else
                f"free-running at real_time_factor {cfg['real_time_factor']:g}")
        files = ', '.join(params_files) if params_files else 'none (defaults and -p only)'
        return (f'waiting for {self.awaited_inputs()}; parameter file {files}; '
                f"{self.steps} steps of {cfg['control_period']:g} s, {mode}")

    def end_line(self):
        """Return the INFO line a node run on its own logs at its end: figures and outcome."""
        figures = self.run_figures()
        if self.fault:
            outcome = 'fault'
        elif self.interrupted:
            outcome = f'interrupted by {self.interrupted}'
        else:
            outcome = 'finished'
        if self.started_at is None and not figures['steps']:  # no figure means anything
            line = f'{outcome} before its first step: steps 0 of {self.steps}'
            return f'{line}; {self.fault}' if self.fault else line
        factor, sim = figures['real_time_factor'], figures['sim_time_s']
        parts = [f"steps {figures['steps']} of {self.steps}",
                 'sim time ' + ('-' if sim is None else f'{sim:.3f} s'),
                 f"wall time {figures['wall_time_s']:.3f} s",
                 'real-time factor ' + ('-' if factor is None else f'{factor:.2f}')]
        if not self.config['lockstep']:
            parts[-1] += f" (asked {self.config['real_time_factor']:g})"
            note = self.skipped_note()
            if note:
                parts.append(note)
        if self.get_parameter('use_sim_time').value:
            parts.append(f'ROS clock {self.get_clock().now().nanoseconds / 1e9:.3f} s '
                         '(use_sim_time)')
        line = f"{outcome}: {', '.join(parts)}"
        return f'{line}; {self.fault}' if self.fault else line

    def log_progress(self):
        """Log how far the run is (a timer calls it every PROGRESS_PERIOD s of wall time)."""
        if self.started_at is None or self.done:
            return
        figures = self.run_figures()
        factor = figures['real_time_factor']
        self.get_logger().info(
            f"step {figures['steps']} of {self.steps} "
            f"({100.0 * figures['steps'] / max(self.steps, 1):.0f} %), real-time factor "
            + ('-' if factor is None else f'{factor:.2f}'))

    def close(self):
        """Close what must not be left open when the process ends (the recorder: its bag)."""

    def cut_off(self):
        """Send nothing more, to DDS or in-process readers: a stuck callback may still publish."""
        for publisher in self.graph_publishers:
            publisher.sends = ()
            publisher.send = publisher.publish

    def answered(self, expecting):
        """Count one answered step; then wait for `expecting`, or finish after the last step."""
        self.steps_answered += 1
        if self.debug:
            self.get_logger().debug(f'answered step {self.steps_answered - 1} of {self.steps}; '
                                    f'next: {self.resolved_names(expecting)}')
        if self.steps_answered >= self.steps:
            self.done = True
        else:
            self.wait_for(expecting)

    def graph_subscription(self, msg_type, topic, callback):
        """Subscribe raw to a graph topic: the callback gets the CDR bytes (see messages)."""
        subscription = self.create_subscription(msg_type, topic.name, callback, GRAPH_QOS,
                                                raw=True)
        self.graph_subscriptions.append((subscription, callback))
        return subscription

    def resolved(self, topic):
        """Return the name a graph topic has for this node: expanded and remapped, as rcl does."""
        return self.resolve_topic_name(topic.name, only_expand=False)

    def peer_counts(self, topic):
        """Return (publishers, subscribers) of a graph topic, on DDS or the in-process bus."""
        name = self.resolved(topic)
        if self.bus is not None:
            return self.bus.counts(name)
        return self.count_publishers(name), graph_readers(self, name)

    def check_step(self, topic, stamp_ns, awaited, values=None, first=None, unstarted=False):
        """
        Raise MessageError unless a message on `topic` stamped `stamp_ns` is step `awaited`'s.

        `first`: the node has taken no input yet (by default: it answered no step);
        `unstarted`: see stamps.check_step.
        """
        if awaited is not None and stamp_ns == awaited * self.period_ns:
            return  # the graph's own message: the step path, thousands of times a second
        check_step(topic.name, stamp_ns, awaited, self.period_ns, self.steps, values,
                   self.steps_answered == 0 if first is None else first, unstarted)

    def graph_publisher(self, msg_type, topic, qos=GRAPH_QOS):
        """
        Create the GraphPublisher of a graph topic.

        Before its first message it waits until the readers the graph expects (and the
        recorder, with wait_for_recorder) have matched it. Seeing a reader in the graph is not
        enough across processes: the reader may be known to the plant's participant before this
        publisher has matched it, and a reliable volatile publisher drops what it sends before
        that.
        """
        publisher = GraphPublisher(
            self, self.create_publisher(msg_type, topic.name, qos), topic)
        self.graph_publishers.append(publisher)
        return publisher

    def record_in_process(self, recorder):
        """
        Hand every message this node publishes to `recorder`, besides its other readers.

        `recorder` is a RecorderNode of this process made with subscribe=False; call this before
        the first publish. The bytes are those a raw subscription delivers, so the bag is the
        same (tested). What is saved is the recorder's DDS reader on each topic, a delivery per
        message through rclpy and Fast DDS, as rclcpp's intra-process communication saves it for
        C++. Only the graph's own messages reach the bag this way, so the runner does it only for
        an isolated graph with no other publishers (run_graph's `recording`).
        """
        self.recorder_readers = 0
        for publisher in self.graph_publishers:
            publisher.taps.append(recorder.intake[publisher.topic])

    def after_run(self, timeout_sec=10.0):
        """Finish the node's work once it stopped spinning, before it is destroyed (run_node)."""
        if not self.config['lockstep']:
            # Free-running, no graph node needs a message once its node is done: the run is
            # over. Only the others (the recorder) are waited for.
            self.answered_topics = {publisher.topic for publisher in self.graph_publishers}
        self.flush_publishers(timeout_sec)

    def flush_publishers(self, timeout_sec=10.0):
        """
        Wait until the readers have what this node published: each acknowledged it or left.

        A node exiting right after its last message (the controller after the last tau) would
        otherwise take it with it. Readers acknowledge on Fast DDS's heartbeats, seconds apart,
        but they leave as soon as they are done, and in lockstep the exits then cascade: the
        recorder leaves once its bag is complete; the plant, whose last messages were answered
        (`answered_topics`), waits only for readers from outside the graph (the recorder); the
        controller, done once the filter answered its last alpha1, for the plant and the
        recorder; the reference and the filter for the controller.

        The limit is longer than Fast DDS's heartbeat period (3 s): a sample the reader missed
        is sent again only after a heartbeat and its negative acknowledgement, so a writer that
        leaves sooner takes it with it. A reader that stays (`ros2 topic echo`) acknowledges at
        the next heartbeat, so it costs at most that period, not the limit.
        """
        deadline = time.monotonic() + timeout_sec
        waiting = [p for p in self.graph_publishers if p.matched and p.dds]
        while waiting and time.monotonic() < deadline:
            waiting = [p for p in waiting if p.unacknowledged(p.topic in self.answered_topics)]
            if waiting:
                time.sleep(0.01)

    def wait_for(self, expecting):
        """
        Say which input the node waits for next, as 'topic (publisher)'.

        Called whenever an awaited input arrived; it restarts the lockstep watchdog.
        """
        now = time.monotonic()
        if not self._heard_any:  # once the run is under way, the step path skips this
            if self.expecting is None:
                self._watchdog = self.wall_timer(0.1, self._check_waiting)
            else:
                self._heard_any = True
                if self.started_at is None:
                    self.started_at = now
        self.expecting = expecting
        self._since = now

    def awaited_inputs(self):
        """Return what the node waits for, as 'topic (publisher)', for the watchdog's report."""
        return self.resolved_names(self.expecting)

    def resolved_names(self, text):
        """Return `text` with each graph topic's name as this node resolves it (remaps, ns)."""
        if self._resolving is None:
            names = sorted((t.name for t in topics.TOPICS), key=len, reverse=True)
            pattern = re.compile(r'(?<![\w/])(' + '|'.join(map(re.escape, names)) + r')(?![\w/])')
            by_name = {t.name: self.resolved(t) for t in topics.TOPICS}
            self._resolving = pattern, by_name
        pattern, by_name = self._resolving
        return pattern.sub(lambda found: by_name[found[1]], text or '')

    def topic_gaps(self, topic):
        """
        Return what graph topic `topic` lacks, as [] or ['NAME (what is missing)'].

        NAME is the topic as this node resolves it; what may be missing is its publisher, or
        subscribers the graph expects (its nodes, and the recorder with wait_for_recorder),
        named.
        """
        name = self.resolved(topic)
        publishers, have = self.peer_counts(topic)
        missing = []
        if publishers < 1:
            missing.append(f'publisher {topic.publisher} missing')
        expected = topic.subscribers + ((RECORDER,) if self.recorder_readers else ())
        if have < len(expected):
            if self.bus is not None:
                present = self.bus.readers[name]
            else:
                present = {i.node_name for i in self.get_subscriptions_info_by_topic(name)
                           if i.qos_profile.reliability == ReliabilityPolicy.RELIABLE}
            absent = [n for n in expected if n not in present] or expected
            missing.append(f"subscriber{'s' if len(absent) > 1 else ''} {', '.join(absent)} "
                           f'missing, {have} of {len(expected)}')
        return [f"{name} ({'; '.join(missing)})"] if missing else []

    def startup_deadline(self):
        """Return the s a node waits for its peers before the first step (None: no deadline)."""
        return self.config['startup_timeout'] or None

    def log_waiting(self, waited, missing):
        """Say, every WAIT_LOG_PERIOD, what is `missing` before the first step, after `waited`."""
        if waited < self._wait_logged + WAIT_LOG_PERIOD:
            return
        self._wait_logged = waited
        deadline = self.startup_deadline()
        until = (f'up to startup_timeout, {deadline:g} s' if deadline is not None else
                 'without a deadline before the first step (startup_timeout sets one)')
        self.get_logger().info(f'after {waited:.0f} s {missing}: waiting {until}')

    def _check_waiting(self):
        if self.done:
            return
        cfg = self.config
        if not cfg['lockstep'] and self.plant_left():
            # Free-running, a node may never see the last step (it skipped it), so the plant's
            # end is the run's; what is still in flight is answered before the node exits.
            self.get_logger().info('the plant left the graph: the run is over')
            self.done = True
            return
        waited = time.monotonic() - self._since
        period = 0.0 if cfg['lockstep'] else cfg['control_period'] / cfg['real_time_factor']
        if not self._heard_any:
            # Before its first input the plant is still gathering its peers, which it reports
            # itself; once it starts, the first input is due within peer_timeout.
            if cfg['lockstep'] and self.plant_gone(cfg['peer_timeout']):
                self.stop(f'{self.get_name()}: the plant left the graph before '
                          f'{self.awaited_inputs()} came, and none came back within '
                          f"peer_timeout ({cfg['peer_timeout']:g} s): start the graph again")
                return
            deadline = self.startup_deadline()
            if deadline is None:
                self.log_waiting(waited, f'still no {self.awaited_inputs()}')
            elif waited > deadline + cfg['peer_timeout'] + period:
                self.stop(f'{self.get_name()}: waited {waited:.1f} s for '
                          f'{self.awaited_inputs()} before the first step (startup_timeout '
                          f"{deadline:g} s + peer_timeout {cfg['peer_timeout']:g} s)")
            else:
                self.log_waiting(waited, f'still no {self.awaited_inputs()}')
        elif waited > cfg['peer_timeout'] + period:
            self.stop(f'{self.get_name()}: waited {waited:.1f} s for {self.awaited_inputs()} '
                      f"(peer_timeout {cfg['peer_timeout']:g} s)")

    def plant_left(self):
        """Tell whether the plant was in the graph and has left it (no joint_states publisher)."""
        publishers = self.peer_counts(topics.JOINT_STATES)[0]
        if publishers:
            self._plant_seen = True
        return self._plant_seen and not publishers

    def plant_gone(self, seconds):
        """
        Tell whether the plant left the graph `seconds` ago or more, and none came back.

        In lockstep a node whose first input has not come when the plant has left (it faulted
        on step 0, refused, was killed) would wait for ever: without a plant no step comes.
        A plant started again within `seconds` (peer_timeout) is waited for.
        """
        if not self.plant_left():
            self._plant_left_at = None
            return False
        now = time.monotonic()
        if self._plant_left_at is None:
            self._plant_left_at = now
        return now - self._plant_left_at >= seconds

    @property
    def done(self):
        return self._done

    @done.setter
    def done(self, value):
        self._done = value
        if value:
            if self.ended_at is None:
                self.ended_at = time.monotonic()
            for callback in self.done_callbacks:
                callback(self)

    def reject(self, error: MessageError, topic=None):
        """
        Log a bad input (throttled) and keep the last valid one; in lockstep, stop the run.

        With `topic`, the fault names the nodes that publish on it when there are several: the
        message may be theirs. A node under way never stops for another graph's messages (one
        started later on the same topics, which refuses before its first step): it only counts
        them, with one warning. It knows them by their publisher, a second node of the graph's
        name on the topic (publisher_verdict); while that is not yet known, the verdict waits
        (the message is not used either way).
        """
        self.rejected += 1
        if self.debug:  # every one, in full: the lines below are throttled, or only the first
            where = f' on {self.resolved(topic)}' if topic is not None else ''
            self.get_logger().debug(f'rejected message {self.rejected}{where}: {error}')
        if not self.lockstep:
            self.get_logger().error(f'rejected message: {error}', throttle_duration_sec=1.0,
                                    throttle_time_source_type=self.steady_clock)
            return
        if self.fault is not None:
            return  # the run is over: what else comes is only counted
        if topic is None or self.bus is not None:
            self.stop(f'{self.get_name()}: rejected message in lockstep: {error}')
            return
        if topic in self._unsure or topic in self._strangers_on:
            # a verdict on this topic's publishers is pending, or another graph was seen on it,
            # whose messages in flight may come after it left: counted
            return
        verdict, nodes = self.publisher_verdict(topic)
        if self.started_at is None or verdict == 'foreign':
            self._stop_rejected(error, topic, nodes)
        elif verdict == 'another graph':
            self._strangers(error, topic, nodes)
        else:  # 'unsure': decided by _check_unsure within STRANGER_SETTLE
            self._unsure[topic] = (error, time.monotonic() + STRANGER_SETTLE, len(nodes) > 1)
            if self._unsure_timer is None:
                self._unsure_timer = self.wall_timer(0.1, self._check_unsure)

    def publisher_verdict(self, topic):
        """
        Return (verdict, publishers by full name) of a graph topic, to place a rejected message.

        'another graph': two or more nodes of the graph's publisher name (its namespace too)
        publish the topic. 'foreign': a node of another name does (a probe, an injector).
        'unsure': neither, yet: a publisher whose node rmw_dds_common has not named (it learns
        a remote node's name after its endpoints, and its messages may come first), or none but
        the graph's own (the sender's endpoint not yet in the graph, or gone).
        """
        infos = self.get_publishers_info_by_topic(self.resolved(topic))
        nodes = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        own = f"{self.get_namespace().rstrip('/')}/{topic.publisher}"
        if nodes.count(own) > 1:
            return 'another graph', nodes
        if any(n != own and not n.endswith('/' + UNKNOWN_NODE) for n in nodes):
            return 'foreign', nodes
        return 'unsure', nodes

    def _check_unsure(self):
        """
        Decide the pending verdicts on rejected messages (a timer, every 0.1 s).

        A publisher named as the graph's (another graph) or as a foreign node settles it; one
        seen unnamed that left unnamed was another ROS process's, gone: another graph's too.
        After STRANGER_SETTLE, a publisher still unnamed (a DDS participant outside ROS) or
        none but the graph's own is a fault, as before the first step.
        """
        now = time.monotonic()
        for topic, (error, deadline, seen_other) in list(self._unsure.items()):
            if self.fault is not None:
                break
            verdict, nodes = self.publisher_verdict(topic)
            seen_other = seen_other or len(nodes) > 1
            if verdict == 'another graph' or (verdict == 'unsure' and seen_other
                                              and len(nodes) == 1):
                del self._unsure[topic]
                self._strangers(error, topic, nodes)
            elif verdict == 'foreign' or now > deadline:
                self._unsure.clear()  # the run is over: what else comes is only counted
                self._stop_rejected(error, topic, nodes)
            else:
                self._unsure[topic] = (error, deadline, seen_other)
        if (not self._unsure or self.fault is not None) and self._unsure_timer is not None:
            self._unsure_timer.cancel()
            self._unsure_timer = None

    def _strangers(self, error, topic, nodes):
        """Say once that another graph publishes on the topics: its messages are only counted."""
        self._strangers_on.add(topic)
        if not self._strangers_said:
            self._strangers_said = True
            own = f"{self.get_namespace().rstrip('/')}/{topic.publisher}"
            count = nodes.count(own)
            who = (f'{count} nodes named {own}' if count > 1 else
                   'a node that left before it was named')
            self.get_logger().warning(
                f'another graph publishes on {self.resolved(topic)} ({who}): its messages are '
                f'rejected and counted, this run goes on; first: {error}')

    def _stop_rejected(self, error, topic, nodes):
        """Stop the run for a rejected message, naming the topic's publishers if several."""
        reason = f'{self.get_name()}: rejected message in lockstep: {error}'
        if len(nodes) > 1:
            reason += f" (publishers of {self.resolved(topic)}: {', '.join(nodes)})"
        self.stop(reason)

    def stop(self, reason):
        """Stop the run with `reason` as the node's fault (the first reason stays)."""
        if self.fault is None:
            self.fault = reason
            self.get_logger().error(reason)
        self.done = True


class GraphPublisher:
    """
    The publisher of one graph topic: each message's CDR bytes to DDS and to in-process readers.

    The first message waits until the DDS readers the graph expects have matched; from then on
    every message goes to the same fixed list of receivers (`sends`). The nodes send each
    message with `send`: `publish`, or, once the first message fixed the receivers to a single
    in-process one (in_process.connect: the bus, which hands the recorder its copy), that
    receiver itself, so a step's messages pay no call of their own here.
    """

    def __init__(self, node, publisher, topic):
        self.node, self.publisher, self.topic = node, publisher, topic
        # In-process readers, callables taking the bytes: the recorder
        # (GraphNode.record_in_process) and the in-process bus (nodes.in_process).
        self.taps = []
        self.dds = True  # False once in_process.connect carries the messages: no DDS publish
        self.sends = None  # the receivers of every message, fixed by the first publish
        self.send = self.publish

    @property
    def matched(self):
        """Whether the first message went out (its expected readers had matched)."""
        return self.sends is not None

    @property
    def expected(self):
        """Return the DDS readers to wait for before the first message (graph and recorder)."""
        return len(self.topic.subscribers) + self.node.recorder_readers

    def unacknowledged(self, answered=False):
        """
        Tell whether a reader still subscribed may lack a message of this publisher.

        With `answered`, the graph's own readers of the topic (topic.subscribers, by node name)
        are known to have it, and only the others count: a recorder, `ros2 bag record`, a probe.
        """
        infos = self.node.get_subscriptions_info_by_topic(self.publisher.topic_name)
        readers = [i for i in infos if not (answered and i.node_name in self.topic.subscribers)]
        return bool(readers) and not self.publisher.wait_for_all_acked(Duration(nanoseconds=0))

    def publish(self, data):
        """Send one message's CDR bytes (arm_ftc.messages) to every reader."""
        sends = self.sends
        if sends is None:
            if self.dds and not self._readers_matched():
                return
            sends = self.sends = (((raw_publisher(self.publisher),) if self.dds else ())
                                  + tuple(self.taps))
            if len(sends) == 1 and not self.dds:
                self.send = sends[0]
        try:
            for send in sends:
                send(data)
        except RCLError:  # only the DDS send, the first, calls rcl
            self._publish_held_up(data)

    def _publish_held_up(self, data):
        """
        Send `data` again until DDS takes it; stop the node if none takes it for peer_timeout.

        A reliable KEEP_ALL writer keeps each message until every matched reader has it, and
        Fast DDS refuses a write ("cannot publish data") once its history is full: a reader
        that takes nothing holds it up, such as another graph's node that refused and has not
        yet left. The message is then in no reader's hands, not even this graph's, so it is
        sent again (the step waits) until that reader takes or leaves.
        """
        if self.node.fault is not None:
            return  # the run is over: no step waits for this message
        send = self.sends[0]
        timeout = self.node.config['peer_timeout']
        deadline = time.monotonic() + timeout
        while True:
            time.sleep(0.01)
            try:
                send(data)
                break
            except RCLError:
                if time.monotonic() > deadline:
                    readers = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in
                                     self.node.get_subscriptions_info_by_topic(
                                         self.publisher.topic_name))
                    self.node.stop(f'{self.node.get_name()}: for {timeout:g} s (peer_timeout) '
                                   f'DDS refused its messages on {self.publisher.topic_name}: '
                                   f"a reader takes none of them (readers: {', '.join(readers)})")
                    return
        for tap in self.sends[1:]:
            tap(data)

    def _readers_matched(self):
        """
        Wait up to peer_timeout for the expected DDS readers; stop the node if none come.

        The first message of a node is its first step's (the plant starts once the graph shows
        every reader), so this is a wait of the run, not of its start-up. Once the node has
        stopped, nothing waits: the inputs queued meanwhile (free-running, a /clock a tick)
        would each wait peer_timeout again, and the node would not exit.
        """
        if self.node.fault is not None:
            return False
        timeout = self.node.config['peer_timeout']
        start = time.monotonic()
        deadline, grace = start + timeout, start + min(LISTED_GRACE, timeout)
        while True:
            count = self.publisher.get_subscription_count()
            needed, listed = self._readers_due()
            if count >= max(needed, listed):
                return True
            now = time.monotonic()
            if count >= needed and now > grace:
                return True  # what is listed and still unmatched is taken as gone
            if now > deadline:
                gaps = '; '.join(self.node.topic_gaps(self.topic)) or (
                    f'{self.publisher.topic_name} ({count} of {needed} subscribers matched)')
                self.node.stop(f'{self.node.get_name()}: after {timeout:g} s (peer_timeout) '
                               f'its first message still lacks readers: {gaps}')
                return False
            time.sleep(0.001)  # matching happens in the middleware's threads

    def _readers_due(self):
        """
        Return (needed, listed): the DDS readers to match before a first message, and those seen.

        Needed: the graph's expected readers and the best-effort ones listed (the /clock readers
        of use_sim_time), which are none of them. Listed: every reader the node sees on the
        topic that can match it (a recorder not waited for, `ros2 topic echo`). Fast DDS lists a
        reader before the writer has matched it, and a volatile writer sends a reader nothing it
        wrote before that; so a count that an extra reader fills would let the first message go
        while an expected reader is listed but not yet matched, and that reader would never get
        it (a stall at step 0): the first message waits for every listed reader, up to
        LISTED_GRACE once the needed ones have matched. A reader of another type, or one asking
        a volatile writer for transient local durability, never matches and is not counted.
        """
        infos = self.node.get_subscriptions_info_by_topic(self.publisher.topic_name)
        volatile = self.publisher.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL
        matchable = [i for i in infos if i.topic_type == self.topic.type_name and not (
            volatile and i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)]
        best_effort = sum(i.qos_profile.reliability != ReliabilityPolicy.RELIABLE
                          for i in matchable)
        return self.expected + best_effort, len(matchable)


def graph_readers(node, name):
    """
    Return the readers of topic `name` that can be the graph's: the reliable ones (GRAPH_QOS).

    rclpy's TimeSource subscribes best-effort to /clock in every node with use_sim_time; such a
    reader must not stand in for the reference or the recorder the plant waits for.
    """
    return sum(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
               for i in node.get_subscriptions_info_by_topic(name))


def declare_and_resolve(node, sections, graph=None):
    """
    Check the node's parameters as arm_ftc.parameters does, then declare them with ROS descriptors.

    The values are checked before they are declared, so a bad one is the schema's one-line
    error, not rclpy's. With `graph` (the GraphParameters of the node's ROS arguments), what rcl
    gave the node must equal what the graph model says it reads: a value rcl dropped or changed
    is refused, not run with.
    """
    overrides = parameter_values(node)
    for name in overrides:
        check_known(name)
    declared = parameters_of(*sections)
    given = {p.name: overrides[p.name] for p in declared
             if overrides.get(p.name) not in (None, [])}
    name = getattr(node, 'node_name', node.get_name())
    if graph is not None and name in NODES:
        expected = graph.view(name)
        for parameter in declared:
            got, want = given.get(parameter.name), expected.get(parameter.name)
            if not same_value(got, None if want == [] else want):
                origin = graph.origins[name].get(parameter.name, 'no file or rule')
                raise ConfigError(f'parameter {parameter.name!r}: rcl gave the node {got!r}, but '
                                  f'{origin} sets {want!r}')
    model = None
    if given.get('model') == 'urdf' and not given.get('urdf.file') and name != 'plant':
        model = make_run_model(given, wait_for_description(node, given))
    # The whole graph's parameters, which the defaults of a URDF arm derive from, as the loop.
    config = resolve(given, sections, model,
                     context=graph.given() if graph is not None else None)
    for parameter in declared:
        node.declare_parameter(parameter.name, parameter.default, descriptor_of(parameter))
    return config


def wait_for_description(node, given):
    """
    Return the URDF the plant serves on robot_description, for a node given no urdf.file.

    As ros2_control's controller manager takes the robot from robot_description, so that a user
    sets the arm in one place (the plant's urdf.file). The topic is transient local: a plant
    already up has it waiting. Waits twice peer_timeout, as a node waits for its first input.
    """
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    got = []
    subscription = node.create_subscription(
        String, topics.ROBOT_DESCRIPTION.name, lambda message: got.append(message.data),
        topics.LATCHED_QOS)
    timeout = 2 * given.get('peer_timeout', SCHEMA['peer_timeout'].default)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0)
        node.destroy_subscription(subscription)
    if not got:
        raise ConfigError(f"parameter 'urdf.file' = '': not given, and no robot_description "
                          f'came in {timeout:g} s (start the plant with urdf.file, or give this '
                          'node urdf.file)')
    return got[0]


def descriptor_of(parameter):
    """Return the ROS ParameterDescriptor of a schema parameter: its rule as range and words."""
    descriptor = ParameterDescriptor(description=parameter.description,
                                     additional_constraints=parameter.constraint,
                                     dynamic_typing=True, read_only=True)
    if parameter.bounds is not None:
        kind, low, high, step = parameter.bounds
        if kind == 'integer':
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=step)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=low, to_value=high, step=step)]
    return descriptor


def init_ros(args, context=None):
    """
    Call rclpy.init with rclpy's signal handlers off; rcl's argument errors are a ConfigError.

    rcl also logs such an error on stderr, a second line: what it writes there during the call
    is held back, and passed on only when the call succeeds. An environment ROS cannot start in
    (paths.ros_environment_problem) is a ConfigError before the call.
    """
    problem = ros_environment_problem()
    if problem:
        raise ConfigError(problem)
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, context=context,
                       signal_handler_options=SignalHandlerOptions.NO)
        except UnknownROSArgsError as error:
            unknown = ' '.join(re.findall(r"'([^']*)'", str(error))) or str(error)
            raise ConfigError(f'unknown ROS arguments: {unknown}') from None
        except RCLError as error:
            raise ConfigError(rcl_message(error)) from None
        else:
            held.seek(0)
            passed_on = held.read()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
    if passed_on:
        sys.stderr.buffer.write(passed_on)
        sys.stderr.flush()


def rcl_message(error):
    """Return the one line of an rcl error, without the C source locations it carries."""
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    text = re.sub(r',? at /\S+:\d+', '', text)
    return text.replace('failed to initialize rcl: ', '')


def run_node(node_class, args=None):
    """
    Run a node on its own (`ros2 run arm_ftc <node>`); return its exit status.

    The status is 2 on bad parameters or arguments, 1 on a fault during the run, 0 when the run
    completes or a signal (SIGINT, SIGTERM, SIGHUP) ends it, and 130 for a Ctrl-C during start-up,
    before the node took over the signals (one line, no traceback; arm_ftc.entry guards the
    imports). The arguments and parameters are checked before ROS starts (GraphParameters), so a
    bad file or value is one line and no DDS participant is made; `-h` or `--help` prints the
    node's usage (arm_ftc.usage). The node is spun like the one-process runner spins the graph
    (arm_ftc.nodes.spinning): EventsExecutor in a worker thread, signals noted in the main thread.
    After a signal the plant publishes no further step and the other nodes answer what is in
    flight: the recorder closes its bag once its last step is whole (or after
    spinning.COMPLETE_STEP_WAIT), and the others leave once it has (GraphNode.incomplete); a second
    signal (spinning.SAME_STOP or more after the first: launch forwards the terminal's SIGINT) ends
    the wait at once. A signal ends the process within about a second when nothing is delayed: if a
    callback does not return (spinning.ExecutorStuck), the recorder's bag is closed from the main
    thread and the process exits with 128 + the signal's number. If the teardown after the run (rcl
    node fini) has not ended within TEARDOWN_LIMIT, the process writes the stacks of its threads
    and exits with the run's status (spinning.exit_if_hung).

    Before its first step a node waits for its peers without a deadline unless startup_timeout
    sets one, saying every WAIT_LOG_PERIOD s what it still lacks; once the run has started,
    peer_timeout applies; it loads numba (core.compiled.load_compiler) while it waits, so that
    no node's first step waits for that. The node logs one INFO line at start (what it waits
    for, the parameter file), one every PROGRESS_PERIOD s of wall time while it runs, and one at
    its end (steps, sim time, wall time, real-time factor; finished, interrupted or fault).
    """
    name = node_class.node_name
    argv = list(sys.argv if args is None else args)
    program, ros = split_ros_arguments(argv)
    if any(arg in ('-h', '--help') for arg in program[1:]):
        print(node_usage(name, sys.modules[node_class.__module__].__doc__))
        return 0
    node = None
    status = 0
    name = node_class.node_name
    try:
        if program[1:]:
            raise ConfigError(f'unknown argument {program[1]!r}: the node takes ROS arguments '
                              f'only (--ros-args --params-file FILE ...; see {name} --help)')
        graph = GraphParameters(ros)
        params_files = graph.files
        node_class.preflight(graph.config(name))
        init_ros(argv)
        try:
            node = node_class(graph=graph)
        except NameValidationException as error:  # a remapped name or namespace
            raise ConfigError(str(error).splitlines()[0]) from None
        spinner, _ = make_executor(node.context)
        finished = Future()
        node.done_callbacks.append(lambda _node: finished.done() or finished.set_result(True))
        if node.done:
            finished.set_result(True)
        spinner.add_node(node)
        node.log_run = True
        node.wall_timer(PROGRESS_PERIOD, node.log_progress)
        interrupted = []
        try:
            # A signal reaches every node of a launch at once: all go on answering what is in
            # flight (the plant publishes no further step) until the recorder has the step
            # under way whole and has left, so that step completes in the bag. The recorder
            # also drains after a normal end, for the last messages of the others, and so does
            # every node of a free-running graph, whose end comes from the plant.
            def stopped():  # the first signal: the run's wall time ends here
                node.mark_ended()
                if hasattr(node, 'halt'):
                    node.halt()

            with stop_signals() as interrupted:
                node.get_logger().info(node.start_line(params_files))
                if node.kernels:  # while discovery runs, not on the path of the first step
                    load_compiler()
                spin_until(spinner, finished, interrupted, stopped,
                           drain_node=node, quiet=0.2,
                           drain_at_end=name == 'recorder' or not node.config['lockstep'])
        except ExternalShutdownException:
            pass
        except ExecutorStuck as stuck:
            node.interrupted, node.stuck = stuck.signal_name, str(stuck)
            node.cut_off()
            node.close()
            node.get_logger().error(f'{node.end_line()}; {stuck}: exiting')
            abandon(128 + signal.Signals[stuck.signal_name])
        node.interrupted = interrupted[0] if interrupted else ''
        spinner.remove_node(node)
        spinner.shutdown()
        node.after_run(timeout_sec=DRAIN_AFTER_SIGNAL if node.interrupted else 10.0)
        node.get_logger().info(node.end_line())
        if node.fault:
            status = 1
    except ConfigError as error:
        print(f'{name}: {error}', file=sys.stderr)
        status = 2
    except RCLError as error:  # rcl rejected what the checks before it let through
        print(f'{name}: {rcl_message(error)}', file=sys.stderr)
        status = 2
    except KeyboardInterrupt:  # Ctrl-C before the signals were taken over
        print(f'{name}: interrupted while starting', file=sys.stderr)
        status = 130
    except ExternalShutdownException:
        pass
    finally:
        # rcl node fini can hang inside Fast DDS, after the run has ended and said so
        with exit_if_hung(TEARDOWN_LIMIT, status):
            if node is not None:
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
    return status
