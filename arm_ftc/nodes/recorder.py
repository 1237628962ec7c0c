"""The recorder node: every topic of the graph, as received, into a rosbag2 MCAP bag."""
from collections import deque
from functools import partial
from pathlib import Path

from arm_ftc import topics
from arm_ftc.bag import CONFIG_RECORD
from arm_ftc.messages import clock_ns
from arm_ftc.nodes.common import GraphNode, run_node
from arm_ftc.nodes.writer_process import BackgroundBagWriter, BagWriteError
from arm_ftc.parameters import RUN_SECTIONS, SECTIONS, to_parameter_file
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import yaml

MESSAGE_TYPES = {'rosgraph_msgs/msg/Clock': Clock, 'sensor_msgs/msg/JointState': JointState,
                 'std_msgs/msg/Float64MultiArray': Float64MultiArray}
RUN_INFO_FILE = 'run_info.yaml'
__all__ = ['CONFIG_RECORD', 'RUN_INFO_FILE', 'RecorderNode', 'main']


class RecorderNode(GraphNode):
    """
    Subscribes raw (serialized) to every topic and writes the bytes as they came.

    Raw subscriptions deliver exactly the CDR bytes on the wire; re-serialising a message with
    rclpy would add uninitialised padding. In lockstep every topic carries one message per step,
    so the i-th message of a topic belongs to step i: it is logged at t_i = i h, and the messages
    of a step are written in the fixed order of topics.TOPICS once the step is complete, so the
    same run gives the same bytes whatever order the executor delivered them in. With lockstep
    false, messages are written as they come, at the latest /clock time.

    A BackgroundBagWriter writes the bag, so that the mcap library's work per message runs in a
    process of its own, beside the graph's steps. A bag that cannot be written (a full disk)
    ends the run as a fault that names `arm-ftc recover`.
    """

    node_name = 'recorder'

    def __init__(self, subscribe=True, **kwargs):
        """
        Take messages by DDS, or with subscribe=False, in-process through `intake`.

        `intake` maps each topic to what takes the bytes of one of its messages, as a raw
        subscription would: GraphNode.record_in_process hands them over in the one-process
        runner.
        """
        super().__init__(self.node_name, sections=SECTIONS, **kwargs)
        cfg = self.config
        self.bag = BackgroundBagWriter(cfg['recorder.output'], overwrite=cfg['recorder.overwrite'])
        self.bag.add_metadata(CONFIG_RECORD,
                              {'parameters_yaml': to_parameter_file(cfg, RUN_SECTIONS)})
        self.queues, self.written, self.publisher_of, self.intake = {}, {}, {}, {}
        self.clock_ns, self.bag_failed = 0, False
        self.names = []
        for topic in topics.TOPICS:
            name = self.resolve_topic_name(topic.name)
            self.intake[topic] = partial(self._on_message, name)
            if subscribe:
                self.create_subscription(MESSAGE_TYPES[topic.type_name], topic.name,
                                         self.intake[topic], topics.GRAPH_QOS, raw=True)
            self.publisher_of[name] = topic.publisher
            self.bag.add_topic(name, topic.type_name, [topics.GRAPH_QOS])
            self.names.append(name)
            self.queues[name] = deque()
            self.written[name] = 0
        self.clock_name = self.names[topics.TOPICS.index(topics.CLOCK)]
        self.lockstep = self.config['lockstep']
        self.empty = set(self.names)  # topics with nothing queued: a step is complete when none is
        self.wait_for('every topic of the graph (all nodes)')

    def awaited_inputs(self):
        step = self.written[self.clock_name]
        missing = [f'{n} ({self.publisher_of[n]})' for n in self.names if n in self.empty]
        return f'step {step} on ' + ', '.join(missing)

    def _on_message(self, name, data):
        if self.bag_failed:
            return
        try:
            if not self.lockstep:
                self.wait_for('any topic of the graph')
                if name == self.clock_name:
                    self.clock_ns = clock_ns(data)
                self.bag.write(name, data, self.clock_ns)
                self.written[name] += 1
                self._check_done()
                return
            queues = self.queues
            queues[name].append(data)
            self.empty.discard(name)
            if not self.empty:
                self.wait_for('the next step')  # the watchdog restarts once a step is complete
                step_ns = self.written[self.clock_name] * self.period_ns
                self.bag.write_many([(n, queues[n].popleft(), step_ns) for n in self.names])
                written = self.written
                for n in self.names:
                    written[n] += 1
                    if not queues[n]:
                        self.empty.add(n)
                if written[self.clock_name] >= self.steps:  # in lockstep every topic has as many
                    self._check_done()
        except BagWriteError as error:
            self._bag_failed(error)

    def _bag_failed(self, error):
        self.bag_failed = True
        for queue in self.queues.values():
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
        return self.message_count + sum(len(q) for q in self.queues.values())

    def finish(self, run_info=None):
        """
        Write what an interrupted step left queued, then close the bag (idempotent).

        `run_info` (wall-clock figures) goes to run_info.yaml beside the bag, not into it, so
        that the same configuration still gives the same bag, byte for byte.
        """
        if self.bag.closed:
            return
        try:
            for n in self.names:
                for data in self.queues[n]:
                    self.bag.write(n, data, self.written[n] * self.period_ns)
                    self.written[n] += 1
                self.queues[n].clear()
            self.empty = set(self.names)
            self.bag.close()
        except BagWriteError as error:
            self._bag_failed(error)
            try:
                self.bag.close()  # ends the writer process, if the error came before close()
            except BagWriteError:
                pass
            return
        if run_info:
            (Path(self.config['recorder.output']) / RUN_INFO_FILE).write_text(
                yaml.safe_dump(run_info))

    def after_run(self):
        """
        Close the bag and leave.

        The nodes that wait in flush_publishers take the recorder's leaving as the sign that it
        has everything.
        """
        self.finish()

    def destroy_node(self):
        self.finish()
        super().destroy_node()


def main(args=None):
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
