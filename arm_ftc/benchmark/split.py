"""
Split a graph step in two: the middleware with empty nodes, and our nodes with no middleware.

- floor: the graph's message pattern with empty callbacks. Each stand-in node answers as the
  real one does (STEP_PATTERN: the same topics, types, QoS, readers and byte sizes, the lockstep
  order of one step) and computes nothing; with `sink`, a stand-in recorder subscribes to every
  topic and writes nothing. This is what rclpy and the rmw cost a step before any arm_ftc code
  runs. In one process it is measured as the runner records, with the recorder's messages
  handed over in-process (GraphNode.record_in_process), so no sink; with one stand-in per
  process, with the sink, as the recorder process subscribes.
- direct: the real nodes, recorder included, built and wired in-process as the runner builds
  them (runner.make_nodes, nodes.in_process), with the bus's deliveries run here, in
  publication order, with no executor: the time our node code takes (math, codecs,
  bookkeeping, bag), with no middleware at all. It writes the same bag as the graph (tested).

Over DDS the one-process graph's time per step is close to the sum of the two (measured side by
side), so the floor bounds it: at least floor + core loop (the math); in-process it is direct
plus the executor's dispatch of the bus's batches. Across processes the graph runs no faster
than its floor. `arm-ftc bench` prints both beside the targets.

    python -m arm_ftc.benchmark.split CONFIG [--steps N] [--sink]
        [--processes | --direct BAG [--no-recorder]]
"""
import argparse
import json
from pathlib import Path
import pickle
import subprocess
import sys
import tempfile
import time

from arm_ftc import topics
from arm_ftc.messages import clock_message, codecs, joint_states_codec, JointStateCodec
from arm_ftc.nodes.rclpy_private import raw_publisher
from arm_ftc.nodes.spinning import make_executor
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

# One step, in order: (node, the topics it waits for, all of the same step; what it publishes
# then). The plant's answer to the last tau starts the next step.
STEP_PATTERN = (
    ('plant', (topics.EFFORT_COMMANDS,), (topics.CLOCK, topics.JOINT_STATES)),
    ('reference', (topics.CLOCK,), (topics.DESIRED_JOINT_STATES,)),
    ('controller', (topics.JOINT_STATES, topics.DESIRED_JOINT_STATES, topics.FILTER_STATE),
     (topics.EFFORT_COMMANDS, topics.FILTER_INPUT, topics.PARAMETER_ESTIMATES,
      topics.CONTROLLER_STATE)),
    ('command_filter', (topics.FILTER_INPUT,), (topics.FILTER_STATE, topics.FILTER_OUTPUT)),
)
# Answers sent a step ahead (nodes/reference.py): twice at the first step, not at the last.
AHEAD = (topics.DESIRED_JOINT_STATES,)
# What a node has for step 0 without a message: the controller, the filter's initial state
# (nodes/command_filter.py), so each filter state it takes is the next step's.
PRIMED = (topics.FILTER_STATE,)
SINK = 'recorder'
NODES = ('plant', 'reference', 'command_filter', 'controller', SINK)
WARM_UP_STEPS = 200  # not timed: the first steps pay for allocation and matching


def payloads(model):
    """Return the bytes of every topic, sized as the graph sends them for `model` (zeros)."""
    zeros = np.zeros(model.n)
    joint_states = joint_states_codec(model)  # a URDF arm's locked and mimic joints too
    every = np.zeros(joint_states.width)
    data = {topics.CLOCK: clock_message(0),
            topics.JOINT_STATES: joint_states.encode(0, every, every, every),
            topics.DESIRED_JOINT_STATES: JointStateCodec(model.joint_names).encode(
                0, zeros, zeros)}
    for topic, codec in codecs(model, stamped=True).items():  # as in lockstep
        data[topic] = codec.encode(*np.zeros((len(codec.rows), len(codec.columns))), stamp_ns=0)
    return data


MESSAGE_TYPES = {'rosgraph_msgs/msg/Clock': Clock, 'sensor_msgs/msg/JointState': JointState,
                 'std_msgs/msg/Float64MultiArray': Float64MultiArray}


def make_node(name, data, steps, context, finished, sink=True):
    """
    Build the stand-in for node `name`; return (node, its start function).

    `finished` gets the plant's timing, or True for the others, once the node has answered
    `steps` steps. Without `sink` no recorder reads the topics.
    """
    if steps <= WARM_UP_STEPS:
        raise ValueError(
            f'steps must exceed the {WARM_UP_STEPS} untimed warm-up steps, not {steps}')
    types = MESSAGE_TYPES
    node = Node(name, context=context)
    rules = [(wait, answer) for who, wait, answer in STEP_PATTERN if who == name]
    # per rule, messages taken and not yet answered, by topic: a step-ahead answer waits there
    state = {'answered': 0, 'timed_from': None,
             'arrived': [{topic: int(topic in PRIMED) for topic in wait} for wait, _ in rules]}
    publishers = {}
    for _, answer in rules:
        for topic in answer:
            # the graph's readers and the sink must be matched before the first message
            publisher = node.create_publisher(types[topic.type_name], topic.name,
                                              topics.GRAPH_QOS)
            publishers[topic] = (publisher, raw_publisher(publisher),
                                 len(topic.subscribers) + int(sink))

    matched = set()

    def publish(topic):
        publisher, send, readers = publishers[topic]
        if topic not in matched:  # as GraphPublisher: checked until matched, then not again
            while publisher.get_subscription_count() < readers:
                time.sleep(0.001)
            matched.add(topic)
        send(data[topic])

    def step_done():
        state['answered'] += 1
        if name == 'plant' and state['answered'] == WARM_UP_STEPS:
            state['timed_from'] = time.perf_counter()
        if state['answered'] >= steps and not finished.done():
            finished.set_result(True if name != 'plant' else
                                (steps - WARM_UP_STEPS, time.perf_counter() - state['timed_from']))
            return True
        return False

    def on_message(index, topic):
        arrived = state['arrived'][index]
        arrived[topic] += 1
        wait, answer = rules[index]
        if not all(arrived.values()):
            return
        for waited in wait:
            arrived[waited] -= 1
        last_rule = index == len(rules) - 1
        if name == 'plant':  # its answer starts the next step: count the step first
            if step_done():
                return
        for topic in answer:
            if topic not in AHEAD:
                publish(topic)
                continue
            if state['answered'] == 0:
                publish(topic)
            if state['answered'] + 1 < steps:
                publish(topic)
        if last_rule and name != 'plant':
            step_done()

    for index, (wait, _) in enumerate(rules):
        for topic in wait:
            node.create_subscription(types[topic.type_name], topic.name,
                                     lambda _msg, i=index, t=topic: on_message(i, t),
                                     topics.GRAPH_QOS, raw=True)
    if name == SINK:
        counts = node.messages_taken = dict.fromkeys(topics.TOPICS, 0)

        def on_any(topic):
            counts[topic] += 1
            if counts[topic] == steps and min(counts.values()) >= steps and not finished.done():
                finished.set_result(True)
        for topic in topics.TOPICS:
            node.create_subscription(types[topic.type_name], topic.name,
                                     lambda _msg, t=topic: on_any(t), topics.GRAPH_QOS, raw=True)

    def start():
        """Publish the plant's first step once every topic has its publisher and readers."""
        for topic in topics.TOPICS:
            if node.count_publishers(topic.name) < 1 or \
                    node.count_subscribers(topic.name) < len(topic.subscribers) + int(sink):
                return False
        for topic in rules[0][1]:
            publish(topic)
        return True
    return node, start


def _spin(executor, finished, start=None, timeout=120.0):
    deadline = time.monotonic() + timeout
    while start is not None and not start():
        executor.spin_until_future_complete(Future(), timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise TimeoutError("the floor's peers never matched")
    while not finished.done():
        executor.spin_until_future_complete(finished, timeout_sec=0.1)
        if time.monotonic() > deadline:
            raise TimeoutError("the floor's run did not finish")


def measure_in_process(model, steps, sink=False):
    """
    Measure the stand-ins in one process on one executor, isolated, as the runner spins them.

    Return {'steps_per_second', 'messages'}: with `sink`, the messages the stand-in recorder
    took, by topic; else None.
    """
    from arm_ftc.runner import graph_context
    with graph_context([]) as context:
        executor, _ = make_executor(context)
        data = payloads(model)
        futures, nodes, start = {}, [], None
        for name in NODES if sink else NODES[:-1]:
            futures[name] = Future()
            node, node_start = make_node(name, data, steps, context, futures[name], sink)
            nodes.append(node)
            executor.add_node(node)
            if name == 'plant':
                start = node_start
        try:
            _spin(executor, futures['plant'], start)
            taken = None
            if sink:
                _spin(executor, futures[SINK])
                taken = {topic.name: count for topic, count in nodes[-1].messages_taken.items()}
        finally:
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
    timed_steps, seconds = futures['plant'].result()
    return {'steps_per_second': timed_steps / seconds, 'messages': taken}


def measure_direct(config_path, duration, output, recorder=True):
    """
    Return (steps, seconds) of the graph's own nodes called directly, recording into `output`.

    See the module's docstring: no middleware, no executor. With recorder=False the graph runs
    without its recorder (`output` unused), so that the difference is the recorder's share.
    """
    from arm_ftc.parameters import load_config
    from arm_ftc.runner import graph_context, make_nodes, ros_arguments
    overrides = {'duration': duration, 'lockstep': True, 'wait_for_recorder': recorder}
    if recorder:
        overrides.update({'recorder.output': str(output), 'recorder.overwrite': True})
    load_config(config_path, overrides)
    with graph_context(ros_arguments(config_path, overrides)) as context:
        nodes = make_nodes(context, 'in_process', 'in_process', recorder=recorder)
        try:
            plant = nodes['plant']
            start = time.perf_counter()
            plant.start()
            plant.bus.deliver_all()
            seconds = time.perf_counter() - start
            faults = [n.fault for n in nodes.values() if n.fault]
            last = nodes['recorder' if recorder else 'plant']
            if faults or not last.done:
                why = faults[0] if faults else f'the {last.get_name()} lacks steps'
                raise RuntimeError(f'direct run stopped at step {plant.step_index}: {why}')
            if recorder:
                nodes['recorder'].finish()
            return plant.step_index, seconds
        finally:
            for node in nodes.values():
                node.destroy_node()


def run_node_process(payloads_file, name, steps):
    """
    Run one stand-in in this process (--node); the plant prints its steps per second.

    The messages' bytes come from `payloads_file` (written by measure_processes), so that a
    stand-in imports rclpy and the message codecs and nothing of the arm.
    """
    data = pickle.loads(Path(payloads_file).read_bytes())
    by_name = {topic.name: topic for topic in topics.TOPICS}
    rclpy.init()
    executor, _ = make_executor(rclpy.get_default_context())
    finished = Future()
    node, start = make_node(name, {by_name[t]: d for t, d in data.items()}, steps,
                            rclpy.get_default_context(), finished)
    executor.add_node(node)
    _spin(executor, finished, start if name == 'plant' else None)
    if name == 'plant':
        timed_steps, seconds = finished.result()
        print(json.dumps({'steps_per_second': timed_steps / seconds}), flush=True)
    # Let the readers have the last messages before this participant leaves.
    executor.spin_until_future_complete(Future(), timeout_sec=0.2)
    rclpy.shutdown()


def measure_processes(config_path, steps, env=None, timeout=120.0):
    """Return the steps per second of the five stand-ins, one per process (as `bench` runs)."""
    from arm_ftc.parameters import load_config
    data = payloads(load_config(config_path).model)
    with tempfile.TemporaryDirectory(prefix='arm_ftc_floor_') as work:
        payloads_file = Path(work) / 'payloads.pickle'
        payloads_file.write_bytes(pickle.dumps({t.name: bytes(d) for t, d in data.items()}))
        processes = {name: subprocess.Popen(
            [sys.executable, '-m', 'arm_ftc.benchmark.split', str(config_path), '--node', name,
             '--payloads', str(payloads_file), '--steps', str(steps)],
            env=env, stdout=subprocess.PIPE if name == 'plant' else subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True) for name in NODES}
        try:
            out, err = processes['plant'].communicate(timeout=timeout)
            if processes['plant'].returncode != 0:
                last = (err.strip().splitlines() or [''])[-1]
                raise RuntimeError(
                    f"floor plant exited {processes['plant'].returncode}: {last}")
            return json.loads(out.strip().splitlines()[-1])['steps_per_second']
        finally:
            for process in processes.values():
                if process.poll() is None:
                    process.kill()
                process.communicate()


def main(argv=None):
    """Run `python -m arm_ftc.benchmark.split ...`: print one figure in steps per second."""
    parser = argparse.ArgumentParser(prog='python -m arm_ftc.benchmark.split',
                                     description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('config', help='a parameter file (its arm sets the message sizes)')
    parser.add_argument('--steps', type=int, default=5000)
    parser.add_argument('--sink', action='store_true',
                        help='in one process, a stand-in recorder subscribed to every topic')
    how = parser.add_mutually_exclusive_group()
    how.add_argument('--processes', action='store_true',
                     help='the floor with one stand-in per process')
    how.add_argument('--direct', metavar='BAG',
                     help='our nodes with no middleware, recording into BAG')
    parser.add_argument('--no-recorder', action='store_true',
                        help='with --direct: the nodes without the recorder (BAG unused)')
    # a child of --processes: one stand-in, the messages' bytes from a file
    parser.add_argument('--node', choices=NODES, help=argparse.SUPPRESS)
    parser.add_argument('--payloads', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.node:
        run_node_process(args.payloads, args.node, args.steps)
        return 0
    from arm_ftc.parameters import load_config
    config = load_config(args.config)
    if args.direct:
        steps, seconds = measure_direct(args.config, args.steps * config['control_period'],
                                        args.direct, recorder=not args.no_recorder)
        rate = steps / seconds
    elif args.processes:
        rate = measure_processes(args.config, args.steps)
    else:
        rate = measure_in_process(config.model, args.steps, args.sink)['steps_per_second']
    print(f'{rate:,.0f} steps/s ({1e6 / rate:.0f} us a step)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
