"""The recorder node: every topic of the graph, as received, into a rosbag2 MCAP bag."""
from functools import partial
from pathlib import Path
import time

from arm_ftc import topics
from arm_ftc.bag.writer import (
    CONFIG_RECORD,
    DirectoryTaken,
    REJECTED,
    RUN_INFO_FILE,
    TOPICS_RECORD,
)
from arm_ftc.messages import clock_ns, tf_messages, TransformCodec
from arm_ftc.nodes.common import GraphNode, run_node
from arm_ftc.nodes.rclpy_private import parameter_values
from arm_ftc.nodes.stamps import Filing
from arm_ftc.nodes.writer_process import BackgroundBagWriter, BagWriteError
from arm_ftc.parameters import (
    check_bag_output,
    ConfigError,
    GraphParameters,
    RUN_SECTIONS,
    to_parameter_file,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
import yaml

MESSAGE_TYPES = {'rosgraph_msgs/msg/Clock': Clock, 'sensor_msgs/msg/JointState': JointState,
                 'std_msgs/msg/Float64MultiArray': Float64MultiArray,
                 'std_msgs/msg/String': String}
# Not in the bag's parameter record: how the graph was started (by hand, by launch, by `sim`),
# not what it computed, so that the same run records the same bag however it was started.
NOT_RECORDED = ('startup_timeout',)
# Lockstep: whole steps handed to the bag at once, at most; the writer process takes them in
# batches of about as many messages as BackgroundBagWriter's own.
HAND_OVER_STEPS = 128
WATCH_PERIOD = 0.1  # s of wall time between two looks for whole steps not yet handed over
# s of wall time between two warnings of messages kept apart; checked before the logger, whose
# throttled call inspects the caller's frame for every message (another graph sends thousands)
APART_WARN_PERIOD = 1.0


class RecorderNode(GraphNode):
    """
    Subscribes raw (serialized) to every topic and writes the bytes as they came.

    Raw subscriptions deliver exactly the CDR bytes on the wire; re-serialising a message with
    rclpy would add uninitialised padding. In lockstep every message carries its step's stamp
    and is filed under that step (nodes.stamps.Filing): it is logged at t_i = i h, and the
    messages of a step are written in the fixed order of topics.TOPICS once the step is
    complete, so the same run gives the same bytes whatever order the executor delivered them
    in. With lockstep false, messages are written as they come, at the latest clock time. A
    message that is no step's (from outside the graph, a duplicate) goes to '<topic>/rejected'
    instead, logged at the step the recorder was at, and is counted (`rejected`).

    A BackgroundBagWriter writes the bag, so that the work per message runs in a process of its
    own, beside the graph's steps. In lockstep the complete steps go to it HAND_OVER_STEPS at a
    time, as one list of messages per topic, so that a step costs the stepping thread little
    more than an append per message. A bag that cannot be written (a full disk) ends the run as
    a fault that names `arm-ftc recover`.

    The topics published once (topics.latched_topics: robot_description) are written ahead of
    step 0, which waits for them, so their place in the bag does not depend on delivery order.

    For a URDF arm the recorder adds /tf_static (the fixed joints, once, after them) and /tf
    (every movable joint, after each step's messages), from the positions joint_states carries
    through the model's `transforms` (messages.TfMessages). In lockstep the bag writer process
    makes /tf from the joint_states it writes (BagWriter.derive), off the stepping thread.
    """

    node_name = 'recorder'
    section = 'recorder'
    kernels = False

    def __init__(self, subscribe=True, **kwargs):
        """
        Make the recorder; with subscribe=False it takes the messages in-process only.

        The nodes of this process then hand it their messages through `intake`
        (GraphNode.record_in_process, the one-process runner). The bag's parameter record is the
        run as the graph's nodes read it (each from its own section and `/**`): the
        GraphParameters of the node's arguments, or of its parameters when it was made without
        them.
        """
        super().__init__(self.node_name, **kwargs)
        cfg = self.config
        graph = self.graph or GraphParameters(overrides={
            name: value for name, value in parameter_values(self).items() if value is not None})
        run = graph.config()
        self.preflight(cfg)
        try:
            self.bag = BackgroundBagWriter(cfg['recorder.output'],
                                           overwrite=cfg['recorder.overwrite'])
        except DirectoryTaken as error:  # two runs into one directory: the later one refuses
            raise ConfigError(str(error)) from None
        except OSError as error:
            raise ConfigError(f"cannot write the bag to {cfg['recorder.output']!r}: "
                              f'{error.strerror or error}') from None
        if self.debug:
            self.bag.on_batch = self._log_batch
        recorded = {name: value for name, value in run.items() if name not in NOT_RECORDED}
        self.bag.add_metadata(CONFIG_RECORD,
                              {'parameters_yaml': to_parameter_file(recorded, RUN_SECTIONS)})
        self.pending = {}  # by recorded name: the messages taken and not yet handed to the bag
        self.written = {}  # by recorded name: the messages handed to the bag
        self.clock_ns = 0
        self.bag_failed = False
        self._apart_warned_at = -APART_WARN_PERIOD  # the first is said at once
        self.types = {}  # recorded topic name -> its type, for the '<topic>/rejected' topics
        self.names = []
        self.publisher_of = {}
        self.lockstep = self.config['lockstep']
        self.intake = {}  # by topic: takes the bytes of one message, as a raw subscription would
        for topic in topics.TOPICS:
            name = self.resolve_topic_name(topic.name)
            self.publisher_of[name] = topic.publisher
            self.bag.add_topic(name, topic.type_name, [topics.GRAPH_QOS])
            self.types[name] = topic.type_name
            self.names.append(name)
            self.pending[name] = []
            self.written[name] = 0
            self.intake[topic] = (self._intake_of(name, subscribe) if self.lockstep else
                                  partial(self._take, self._file, name))
            if subscribe:
                self.create_subscription(MESSAGE_TYPES[topic.type_name], topic.name,
                                         self.intake[topic], topics.GRAPH_QOS, raw=True)
        recorded_as = {t.name: n for t, n in zip(topics.TOPICS, self.names)}
        # Fed in-process, the recorder takes only the messages of this process's publishers,
        # each step's once, in order: there is nothing to file apart.
        self.filing = Filing(cfg.model, cfg['lockstep'], self.period_ns, self.steps,
                             dict(zip(self.names, topics.TOPICS))) if subscribe else None
        self.clock_name = self.names[topics.TOPICS.index(topics.CLOCK)]
        self.ahead_name = self.names[topics.TOPICS.index(topics.DESIRED_JOINT_STATES)]
        self.columns = [self.pending[n] for n in self.names]
        # Steps to hand to the bag at once: a topic with as many messages queued has the bag
        # take the whole steps if there are as many (the run's last ones as soon as they are)
        self.due = min(HAND_OVER_STEPS, self.steps) if self.steps > 0 else 1
        self.steps_seen = 0  # complete steps at the last look (_watch_steps)
        if self.lockstep:  # the watchdog restarts with whole steps, whatever the batches
            self.wall_timer(WATCH_PERIOD, self._watch_steps)
        self.latched = []  # (name, bytes) of once-published topics, written ahead of the next step
        self.latched_names = []
        self.latched_taken = set()  # the once-published topics whose message came
        for topic in topics.latched_topics(cfg.model):
            name = self.resolve_topic_name(topic.name)
            self.latched_names.append(name)
            self.intake[topic] = partial(self._take, self._file_latched, name)
            if subscribe:
                self.create_subscription(MESSAGE_TYPES[topic.type_name], topic.name,
                                         self.intake[topic], topics.LATCHED_QOS, raw=True)
            self.publisher_of[name] = topic.publisher
            self.bag.add_topic(name, topic.type_name, [topics.LATCHED_QOS])
            recorded_as[topic.name] = name
        self._add_tf(cfg.model)
        self.bag.add_metadata(TOPICS_RECORD, recorded_as)
        self.wait_for('every topic of the graph (all nodes)')

    def _add_tf(self, model):
        """Add /tf (and /tf_static) for a model with transforms (a URDF arm)."""
        self.tf_static = []  # (topic, bytes), written once before the first step
        self.tf = tf_messages(model)  # joint_states bytes, time -> /tf bytes (or None)
        if self.tf is None:
            return
        self.joint_states_name = self.names[topics.TOPICS.index(topics.JOINT_STATES)]
        self.bag.add_topic(topics.TF.name, topics.TF.type_name, [topics.TF_QOS])
        self.bag.derive(topics.TF.name, self.joint_states_name, self.tf)  # in write_steps
        if model.tf_static:
            fixed = TransformCodec([(parent, child) for parent, child, *_ in model.tf_static])
            values = [list(xyz) + list(quaternion) for *_, xyz, quaternion in model.tf_static]
            self.bag.add_topic(topics.TF_STATIC.name, topics.TF_STATIC.type_name,
                               [topics.TF_STATIC_QOS])
            self.tf_static = [(topics.TF_STATIC.name, fixed.encode(0, values))]

    @staticmethod
    def preflight(config):
        """Check that the bag directory is writable, and holds no bag unless recorder.overwrite."""
        check_bag_output(config['recorder.output'], config['recorder.overwrite'])

    def awaited_inputs(self):
        complete = self._complete_steps()
        missing = [f'{n} ({self.publisher_of[n]})' for n in self.publisher_of
                   if (len(self.pending[n]) <= complete if n in self.pending else
                       n not in self.latched_taken)]
        return f'step {self.written[self.clock_name] + complete} on ' + ', '.join(missing)

    def _intake_of(self, name, filed):
        """
        Return the lockstep intake of topic `name`: queue the message under its topic's next step.

        Steps are handed to the bag whole, many at once (_hand_over): when a topic has `due`
        messages queued, every other topic has about as many, for a run's last steps as soon
        as each topic has its last. With `filed` (subscribed, so from anywhere) a message is
        first filed (nodes.stamps.Filing); a bag that failed takes none.
        """
        queue = self.pending[name]
        written = self.written

        def take(data):
            queue.append(data)
            if len(queue) >= self.due:
                self._hand_over()

        def take_filed(data):
            if self.bag_failed:
                return
            reason = self.filing.reason(name, data, written[name] + len(queue))
            if reason:
                self._take(partial(self._keep_apart, reason=reason), name, data)
                return
            if not self._heard_any:
                self._run_began()
            take(data)
        return take_filed if filed else take

    def _take(self, file, name, data):
        """File one message with `file`; a bag that cannot be written ends the run once."""
        if self.bag_failed:
            return
        try:
            file(name, data)
        except BagWriteError as error:
            self._bag_failed(error)

    def _file(self, name, data):
        """Free-running: write a message as it comes, at the latest clock time."""
        if self.filing is not None:
            reason = self.filing.reason(name, data, self.written[name])
            if reason:
                self._keep_apart(name, data, reason)
                return
        self.wait_for('any topic of the graph')
        if name == self.clock_name:
            self.clock_ns = clock_ns(data)
        self._write_static(self.clock_ns)
        self.bag.write(name, data, self.clock_ns)
        self.written[name] += 1
        if self.tf is not None and name == self.joint_states_name:
            tf = self.tf(data, self.clock_ns)
            if tf is not None:
                self.bag.write(topics.TF.name, tf, self.clock_ns)
        if self.written[self.clock_name] >= self.steps:
            self.done = True  # the plant's last step: what follows it is drained (run_node)

    def _run_began(self):
        """
        Take the run's first step message as the recorder's first input: peer_timeout applies.

        Every message of a step follows the plant's step 0, so the run is under way; its first
        whole step may never come (a peer that refuses its input of step 0, or dies), and until
        a first input a node waits without a deadline (GraphNode._check_waiting). The message
        robot_description, served before step 0, and messages kept apart do not count. Only the
        subscribed intake calls it: in one process the runner ends a run refused at step 0.
        """
        self.wait_for('the next step')

    def _file_latched(self, name, data):
        if name in self.latched_taken:
            # the graph's plant publishes it once: another is another graph's (a later one,
            # which refuses), and never replaces this run's arm in the bag
            self._keep_apart(name, data, f'{name}: a second message on a topic the plant '
                             "publishes once, another graph's")
            return
        self.latched_taken.add(name)
        if not self.lockstep:
            self.bag.write(name, data, self.clock_ns)
            return
        self.latched.append((name, data))
        self._hand_over()  # a late one may complete many queued steps

    def _complete_steps(self):
        """Return how many steps are queued whole: every topic has their messages."""
        if len(self.latched_taken) < len(self.latched_names):
            return 0  # step 0 waits for the once-published topics
        return min(map(len, self.columns))

    def _hand_over(self, now=False):
        """
        Write the queued steps that are whole, in one call to the bag (`now`: even the first).

        A step's messages go in the fixed order of topics.TOPICS, at the step's time, the /tf
        a URDF arm's joint_states gives after them (the bag derives it: _add_tf), and, ahead of
        the first step written, the once-published topics and /tf_static.
        """
        if self.bag_failed:
            for queue in self.columns:
                queue.clear()  # nothing more goes to the bag
            return
        count = self._complete_steps()
        written = self.written
        if count and self.started_at is None:
            self.wait_for('the next step')  # the first step: the run is under way
        if not count or not now and count < self.due:
            return  # a topic ahead of the others (the reference's), or the first steps
        step_ns = written[self.clock_name] * self.period_ns
        columns = []
        for queue in self.columns:
            columns.append(queue[:count])
            del queue[:count]
        for name in self.names:
            written[name] += count  # as the bag's batch log line counts them
        try:
            ahead = self.latched + [(n, data) for n, data in self.tf_static]
            if ahead:
                self.bag.write_many([(n, data, step_ns) for n, data in ahead])
                self.latched, self.tf_static = [], []
            self.bag.write_steps(self.names, columns, step_ns, self.period_ns)
        except BagWriteError as error:
            for name in self.names:
                written[name] -= count
            self._bag_failed(error)
            return
        self.wait_for('the next step')  # the watchdog restarts once steps are complete
        remaining = self.steps - written[self.clock_name]
        self.due = min(HAND_OVER_STEPS, remaining) if remaining > 0 else 1
        if written[self.clock_name] >= self.steps:  # in lockstep every topic has as many
            self._check_done()

    def _watch_steps(self):
        """Restart the watchdog (GraphNode.wait_for) if whole steps came since the last look."""
        steps = self.written[self.clock_name] + self._complete_steps()
        if steps > self.steps_seen:
            self.steps_seen = steps
            self.wait_for('the next step')

    def _log_batch(self, messages, first_ns, last_ns):
        self.get_logger().debug(f'bag: {messages} messages, t = {first_ns / 1e9:.3f} .. '
                                f'{last_ns / 1e9:.3f} s, handed to the writer process '
                                f'({self.steps_made()} steps written)')

    def _write_static(self, time_ns):
        if self.tf_static:
            self.bag.write_many([(n, data, time_ns) for n, data in self.tf_static])
            self.tf_static = []

    def _keep_apart(self, name, data, reason):
        """
        Record a message that is no step's on '<name>/rejected', and count it.

        Once the recorder's run is over (its last step, a fault, a refusal before step 0) such
        a message is only counted: it belongs to no step the bag can still get, and another
        graph's traffic, thousands a second, must not keep a stopped recorder busy writing and
        warning while it drains and leaves.
        """
        self.rejected += 1
        if self.done:
            return
        if self.lockstep:
            self._hand_over(now=True)  # after the steps already whole, as each was written
        if self.debug:
            self.get_logger().debug(f'kept apart {self.rejected} on {name}{REJECTED} '
                                    f'({len(data)} bytes): {reason}')
        now = time.monotonic()
        if now - self._apart_warned_at >= APART_WARN_PERIOD:
            self._apart_warned_at = now
            self.get_logger().warning(f'kept apart on {name}{REJECTED}: {reason}')
        if name + REJECTED not in self.types:
            self.types[name + REJECTED] = self.types[name]
            self.bag.add_topic(name + REJECTED, self.types[name], [topics.GRAPH_QOS])
        step_ns = self.written[self.clock_name] * self.period_ns
        self.bag.write(name + REJECTED, data, self.clock_ns if not self.lockstep else step_ns)

    def _bag_failed(self, error):
        self.bag_failed = True
        self.due = 1  # each message that still comes is dropped as it comes (_hand_over)
        for queue in self.columns:
            queue.clear()
        self.stop(f'recorder: {error}; the bag ends at its last complete chunk: '
                  f'`arm-ftc recover {self.bag.mcap_path} OUT_DIR` makes a new bag of it')

    def _check_done(self):
        if not self.done and all(count >= self.steps for count in self.written.values()):
            self.done = True

    @property
    def message_count(self):
        return sum(self.written.values())

    def progress(self):
        """Messages taken so far, written or still queued for their step."""
        return self.message_count + sum(map(len, self.columns))

    def _queued_steps(self):
        """
        Return the steps taken in part: (the first, how many, {topic: the first step it lacks}).

        The first is the oldest step not written (in lockstep every topic has as many written).
        A step is taken in part when a topic has a message queued for it and another none. The
        reference sends each step's message a step ahead (nodes/reference.py), so its last one
        queued alone makes no step part-received. Free-running, messages are written as they
        come: none is.
        """
        first = self.written[self.clock_name]
        if not self.lockstep:
            return first, 0, {}
        complete = self._complete_steps()  # whole, not yet handed to the bag
        first += complete
        have = {n: len(self.pending[n]) - complete for n in self.names}
        count = max(have[n] - (n == self.ahead_name) for n in self.names)
        if count <= 0:
            return first, 0, {}
        lacking = {n: first + have[n] for n in self.names if have[n] < count}
        lacking.update({n: first for n in self.latched_names if n not in self.latched_taken})
        return first, count, lacking

    def incomplete(self):
        """Tell whether a step is part-received: drain waits for the rest (GraphNode)."""
        return self._queued_steps()[1] > 0

    def incomplete_note(self):
        """Return the line that says which steps the bag would end on in part, or ''."""
        first, count, lacking = self._queued_steps()
        if not count:
            return ''
        by_step = {}
        for name, step in lacking.items():
            by_step.setdefault(step, []).append(f'{name} ({self.publisher_of[name]})')
        last = first + count - 1
        parts = [f"{'on' if step == last else 'from'} step {step} on {', '.join(names)}"
                 for step, names in sorted(by_step.items())]
        return (f"the bag ends on {count} incomplete step{'s' if count > 1 else ''}: nothing "
                f"came {'; '.join(parts)}")

    def finish(self, run_info=None):
        """
        Write what an interrupted step left queued, then close the bag (idempotent).

        A step left part-received is said in one warning line (incomplete_note). `run_info`
        (wall-clock figures) goes to run_info.yaml beside the bag, not into it, so that the same
        configuration still gives the same bag, byte for byte.
        """
        if self.bag.closed:
            return
        note = self.incomplete_note()
        if note:
            self.get_logger().warning(note)
        try:
            if self.lockstep:
                self._hand_over(now=True)  # the whole steps first, as in a run that went on
            for n, data in self.latched:
                self.bag.write(n, data, 0)
            self.latched = []
            self._write_static(0)
            for n in self.names:
                queue = self.pending[n]
                first = self.written[n]
                self.bag.write_many([(n, data, (first + k) * self.period_ns)
                                     for k, data in enumerate(queue)])
                self.written[n] += len(queue)
                queue.clear()
            self.bag.close()
        except BagWriteError as error:
            self._bag_failed(error)
            try:
                self.bag.close()  # ends the writer process, if the error came before close()
            except BagWriteError:
                pass
            return
        if run_info:
            path = Path(self.config['recorder.output']) / RUN_INFO_FILE
            path.write_text(yaml.safe_dump(run_info))

    def steps_made(self):
        return self.written[self.clock_name] + (self._complete_steps() if self.lockstep else 0)

    def skipped_by_node(self):
        """Return {node: messages of its input it did not answer}, from the recorded counts."""
        written = {topic: self.written[self.resolve_topic_name(topic.name)]
                   for topic in topics.TOPICS}
        return {node: max(0, written[asked] - written[answer])
                for node, (asked, answer) in topics.ANSWERS.items()}

    def skipped_note(self):
        return 'skipped steps: ' + ', '.join(f'{node} {count}'
                                             for node, count in self.skipped_by_node().items())

    def run_info(self):
        """Return the run's wall-clock figures as this recorder saw them (run_info.yaml)."""
        info = dict(self.run_figures(), fault=self.fault or '', interrupted=self.interrupted,
                    lockstep=self.lockstep, use_sim_time=self.get_parameter('use_sim_time').value,
                    rejected={'recorder': self.rejected} if self.rejected else {})
        if self.stuck:
            info['stuck'] = self.stuck
        if not self.lockstep:
            info.update(real_time_factor_asked=self.config['real_time_factor'],
                        skipped_steps=self.skipped_by_node())
        return info

    def close(self):
        self.finish(self.run_info())

    def after_run(self, timeout_sec=None):
        """
        Close the bag and leave.

        The nodes that wait in flush_publishers take the recorder's leaving as the sign that it
        has everything. On its own (ros2 run), the recorder knows where the run stopped, and
        why for itself.
        """
        self.close()

    def destroy_node(self):
        self.finish()
        super().destroy_node()


def main(args=None):
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
