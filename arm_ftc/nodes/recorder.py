"""The recorder node: every topic of the graph, as received, into a rosbag2 MCAP bag."""
from collections import deque
from functools import partial
from pathlib import Path

from arm_ftc import topics
from arm_ftc.bag.writer import BagWriter
from arm_ftc.messages import clock_ns
from arm_ftc.nodes.common import GraphNode, run_node
from arm_ftc.parameters import RUN_SECTIONS, SECTIONS, to_parameter_file
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
import yaml

MESSAGE_TYPES = {'rosgraph_msgs/msg/Clock': Clock, 'sensor_msgs/msg/JointState': JointState,
                 'std_msgs/msg/Float64MultiArray': Float64MultiArray,
                 'std_msgs/msg/String': String}
CONFIG_RECORD = 'arm_ftc.parameters'
RUN_INFO_FILE = 'run_info.yaml'


class RecorderNode(GraphNode):
    """Subscribes raw (serialized) to every topic and writes the bytes as they came.

    Raw subscriptions deliver exactly the CDR bytes on the wire; re-serialising a message with
    rclpy would add uninitialised padding. In lockstep every topic carries one message per step,
    so the i-th message of a topic belongs to step i: it is logged at t_i = i h, and the messages
    of a step are written in the fixed order of topics.TOPICS once the step is complete, so the
    same run gives the same bytes whatever order the executor delivered them in. With lockstep
    false, messages are written as they come, at the latest /clock time.

    The topics published once (topics.latched_topics: robot_description) are written ahead of
    step 0, which waits for them, so their place in the bag does not depend on delivery order.
    """

    node_name = 'recorder'

    def __init__(self, subscribe=True, **kwargs):
        """subscribe=False: no DDS subscriptions; the nodes of this process hand their messages
        to `intake` (GraphNode.record_in_process, the one-process runner)."""
        super().__init__(self.node_name, sections=SECTIONS, **kwargs)
        cfg = self.config
        self.bag = BagWriter(cfg['recorder.output'], overwrite=cfg['recorder.overwrite'])
        self.bag.add_metadata(
    CONFIG_RECORD, {
        'parameters_yaml': to_parameter_file(
            cfg, RUN_SECTIONS)})
        self.queues = {}
        self.written = {}
        self.clock_ns = 0
        self.names = []
        self.publisher_of = {}
        self.intake = {}  # by topic: takes the bytes of one message, as a raw subscription would
        for topic in topics.TOPICS:
            name = self.resolve_topic_name(topic.name)
            self.intake[topic] = partial(self._on_message, name)
            if subscribe:
                self.create_subscription(MESSAGE_TYPES[topic.type_name], topic.name, self.intake[topic],
                                         topics.GRAPH_QOS, raw=True)
            self.publisher_of[name] = topic.publisher
            self.bag.add_topic(name, topic.type_name, [topics.GRAPH_QOS])
            self.names.append(name)
            self.queues[name] = deque()
            self.written[name] = 0
        self.clock_name = self.names[topics.TOPICS.index(topics.CLOCK)]
        self.lockstep = self.config['lockstep']
        self.empty = set(self.names)  # topics with nothing queued: a step is complete when none is
        self.latched = []  # (name, bytes) of once-published topics, written ahead of the next step
        for topic in topics.latched_topics(cfg.model):
            name = self.resolve_topic_name(topic.name)
            self.intake[topic] = partial(self._on_latched, name)
            if subscribe:
                self.create_subscription(MESSAGE_TYPES[topic.type_name], topic.name,
                                         self.intake[topic], topics.LATCHED_QOS, raw=True)
            self.publisher_of[name] = topic.publisher
            self.bag.add_topic(name, topic.type_name, [topics.LATCHED_QOS])
            self.empty.add(name)
        self.wait_for('every topic of the graph (all nodes)')

    def awaited_inputs(self):
        step = self.written[self.clock_name]
        missing = [f'{n} ({self.publisher_of[n]})' for n in self.publisher_of if n in self.empty]
        return f'step {step} on ' + ', '.join(missing)

    def _on_message(self, name, data):
        if not self.lockstep:
            self.wait_for('any topic of the graph')
            if name == self.clock_name:
                self.clock_ns = clock_ns(data)
            self.bag.write(name, data, self.clock_ns)
            self.written[name] += 1
            if self.written[self.clock_name] >= self.steps:
                self.done = True  # the plant's last step: what follows it is drained (run_node)
            return
        queues = self.queues
        queues[name].append(data)
        self.empty.discard(name)
        if not self.empty:
            self._write_step()

    def _on_latched(self, name, data):
        if not self.lockstep:
            self.bag.write(name, data, self.clock_ns)
            return
        self.latched.append((name, data))
        self.empty.discard(name)
        if not self.empty:
            self._write_step()

    def _write_step(self):
        """Write the oldest queued step, once every topic has a message for it."""
        queues = self.queues
        self.wait_for('the next step')  # the watchdog restarts once a step is complete
        step_ns = self.written[self.clock_name] * self.period_ns
        rows = [(n, queues[n].popleft(), step_ns) for n in self.names]
        if self.latched:
            rows = [(n, data, step_ns) for n, data in self.latched] + rows
            self.latched = []
        self.bag.write_many(rows)
        written = self.written
        for n in self.names:
            written[n] += 1
            if not queues[n]:
                self.empty.add(n)
        if written[self.clock_name] >= self.steps:  # in lockstep every topic has as many
            self._check_done()

    def _check_done(self):
        if not self.done and all(count >= self.steps for count in self.written.values()):
            self.done = True

    @property
    def message_count(self):
        return sum(self.written.values())

    def progress(self):
        """Messages taken so far, written or still queued for their step."""
        return self.message_count + sum(len(q) for q in self.queues.values())

    def finish(self, run_info=None):
        """Write what an interrupted step left queued, then close the bag (idempotent).

        `run_info` (wall-clock figures) goes to run_info.yaml beside the bag, not into it, so
        that the same configuration still gives the same bag, byte for byte.
        """
        if self.bag.closed:
            return
        for n, data in self.latched:
            self.bag.write(n, data, 0)
        self.latched = []
        for n in self.names:
            for data in self.queues[n]:
                self.bag.write(n, data, self.written[n] * self.period_ns)
                self.written[n] += 1
            self.queues[n].clear()
        self.empty = set(self.names)
        self.bag.close()
        if run_info:
            (Path(self.config['recorder.output']) /
     RUN_INFO_FILE).write_text(yaml.safe_dump(run_info))

    def steps_made(self):
        return self.written[self.clock_name]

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
                    lockstep=self.lockstep, use_sim_time=self.get_parameter('use_sim_time').value)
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
        has everything.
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
