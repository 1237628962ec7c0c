"""
Run the whole graph in one process: `arm-ftc sim` and `ros2 run arm_ftc sim`.

All nodes share one rclpy context and one executor (the EventsExecutor where rclpy has it). By
default the graph is isolated: its context uses ROS_AUTOMATIC_DISCOVERY_RANGE=OFF, under which
nodes of the same process still match and nothing outside the process does, so two runs on one
machine, or a run beside a user's ROS system, never hear each other. `join_network=True` uses
the environment's ROS_DOMAIN_ID and discovery range instead, to show the run to `ros2 topic`.

An isolated graph has nobody to talk to outside the process, so its nodes hand each other their
messages in-process (nodes.in_process, `transport`), and the recorder too (`recording`): the
same bytes, callbacks and bag as over DDS, without the middleware's trip.
"""
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
import os
import signal
import time

from arm_ftc import topics
from arm_ftc.nodes import in_process
from arm_ftc.nodes.command_filter import CommandFilterNode
from arm_ftc.nodes.common import init_ros
from arm_ftc.nodes.controller import ControllerNode
from arm_ftc.nodes.plant import DISCOVERY_SETTLE, PlantNode
from arm_ftc.nodes.recorder import RecorderNode
from arm_ftc.nodes.reference import ReferenceNode
from arm_ftc.nodes.spinning import (
    abandon,
    ExecutorStuck,
    make_executor,
    spin_until,
    stop_signals,
)
from arm_ftc.parameters import check_bag_output, ConfigError, GraphParameters
import numpy as np
import rclpy
from rclpy.exceptions import NameValidationException
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.task import Future

GRAPH_NODES = (PlantNode, ReferenceNode, CommandFilterNode, ControllerNode)
TRANSPORTS = RECORDINGS = ('in_process', 'dds')


@dataclass
class RunResult:
    """What a run of the graph did: its steps, times, fault or signal, and its nodes."""

    steps: int
    sim_time: float
    wall_time: float
    final_ote: float
    fault: str = ''
    nodes: dict = field(default_factory=dict)
    executor: str = ''
    interrupted: str = ''  # the signal that ended the run early, if one did
    # how the recorder took the messages (run_graph's `recording`), '' with no bag
    recording: str = ''
    transport: str = ''  # how the nodes exchanged them (run_graph's `transport`)
    skipped: dict = field(default_factory=dict)  # free-running: inputs each node did not answer
    asked: float = None  # free-running: the real_time_factor asked for

    @property
    def real_time_factor(self):
        return self.sim_time / self.wall_time if self.wall_time > 0 else float('inf')

    def summary(self):
        """Return the one line `arm-ftc sim` prints at the end of a run."""
        status = (f'FAULT: {self.fault}' if self.fault else
                  f'interrupted by {self.interrupted}' if self.interrupted else 'finished')
        if not self.steps:  # no figure of a run that did not start means anything
            return (f'no step ran  executor {self.executor}  transport {self.transport}  '
                    f'{status}')
        asked = '' if self.asked is None else f' (asked {self.asked:g})'
        skipped = ', '.join(f'{node} {count}' for node, count in self.skipped.items())
        skipped = f'  skipped steps: {skipped}' if skipped else ''
        return (f'steps {self.steps}  sim time {self.sim_time:.3f} s  '
                f'wall time {self.wall_time:.3f} s  '
                f'real-time factor {self.real_time_factor:.2f}{asked}{skipped}  '
                f'final OTE {self.final_ote:.3g} rad  '
                f'executor {self.executor}  transport {self.transport}  {status}')


def fault_of(nodes):
    """Return the first fault among `nodes` ({name: node}), or ''."""
    return next((n.fault for n in nodes.values() if n.fault), '')


@contextmanager
def graph_context(ros_args, join_network=False):
    """
    Yield an initialised rclpy context for one graph; isolated unless `join_network`.

    Isolated means ROS_AUTOMATIC_DISCOVERY_RANGE=OFF for the context, whatever the user's
    environment says: ROS_LOCALHOST_ONLY, which rcl would let override the range (with a
    warning), is left out of it (and ROS_STATIC_PEERS, which would add peers), for the call.
    """
    isolating = {} if join_network else {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF',
                                         'ROS_LOCALHOST_ONLY': None, 'ROS_STATIC_PEERS': None}
    saved = {name: os.environ.get(name) for name in isolating}
    for name, value in isolating.items():
        _set_environ(name, value)
    context = rclpy.Context()
    try:
        # The runner handles SIGINT, SIGTERM and SIGHUP itself (see run_graph), so that an
        # interrupted run ends like a finished one, with its bag closed and indexed.
        init_ros(['arm_ftc_sim', '--ros-args', *ros_args], context)
    finally:
        for name, value in saved.items():
            _set_environ(name, value)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


def _set_environ(name, value):
    if value is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = value


def ros_arguments(params_file, overrides=None):
    """Return the ROS arguments that give every node `params_file` with `overrides` on top."""
    args = ['--params-file', str(params_file)]
    for name, value in (overrides or {}).items():
        args += ['-p', f'{name}:={_ros_literal(value)}']
    return args


def _ros_literal(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple, np.ndarray)):
        return '[' + ','.join(_ros_literal(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _as_parameters(overrides):
    """Return {name: value} as rclpy Parameters, for a Node's parameter_overrides."""
    return [Parameter(name, value=value.tolist() if isinstance(value, np.ndarray) else value)
            for name, value in overrides.items()]


def _check_remaps(ros_args):
    """Refuse the remaps the graph cannot follow: one name for all its nodes."""
    for flag, rule in zip(ros_args, ros_args[1:]):
        if flag in ('-r', '--remap') and rule.partition(':=')[0].rpartition(':')[2] in (
                '__node', '__name'):
            raise ConfigError(f"{flag} {rule}: the graph's nodes keep their names (the others "
                              'find them by name); remap topics, or move the graph with '
                              '-r __ns:=/NAMESPACE')


def _report_progress(progress, plant, steps):
    progress(plant.step_index, steps)


def make_nodes(context, transport, recording, recorder=True, leave_out=(), graph=None):
    """
    Build the graph's nodes in `context`, by name, wired as `transport` and `recording` say.

    The recorder is among them if `recorder`; nodes named in `leave_out` are not built. See
    run_graph for `transport` and `recording`. The nodes are not yet spun. With `graph` (the
    GraphParameters of the context's arguments), its overrides go to every node, and each node
    checks that rcl gave it what the graph model says it reads.
    """
    node_classes = GRAPH_NODES + ((RecorderNode,) if recorder else ())
    nodes = {}
    try:
        tap = recording == 'in_process'
        for cls in node_classes:
            if cls.node_name not in leave_out:
                extra = {'subscribe': False} if cls is RecorderNode and tap else {}
                if graph is not None:
                    extra.update(graph=graph, parameter_overrides=_as_parameters(graph.overrides))
                nodes[cls.node_name] = cls(context=context, **extra)
        if 'recorder' in nodes and tap:
            for name, node in nodes.items():
                if name != 'recorder':
                    node.record_in_process(nodes['recorder'])
        if transport == 'in_process' and nodes:
            in_process.connect(nodes.values())
    except NameValidationException as error:  # a remapped name or namespace
        for node in nodes.values():
            node.destroy_node()
        raise ConfigError(str(error).splitlines()[0]) from None
    except BaseException:
        for node in nodes.values():
            node.destroy_node()
        raise
    return nodes


def run_graph(params_file, overrides=None, *, output=None, overwrite=False, join_network=False,
              executor='events', extra_nodes=(), progress=None, leave_out=(), transport=None,
              recording=None, ros_args=(), on_start=None):
    """
    Run the graph to its duration (or to the first fault); return a RunResult.

    With `output`, a recorder writes every message into a bag there, and the plant waits for it.
    `extra_nodes` are callables taking the context and returning a node to spin with the graph
    (test probes). `progress(step, steps)` is called about once a second; `on_start(config)`
    once every check passed and the nodes are made, before they spin. `leave_out` names graph
    nodes not to start (to test how the others report a missing peer). `ros_args` are more ROS
    arguments for every node, after the parameters: remaps (`-r joint_states:=js`,
    `-r __ns:=/arm1`).

    `transport`: 'in_process', the nodes hand each other their messages inside the process
    (nodes.in_process: the bytes DDS would deliver, from the executor, in publication order), or
    'dds', every message goes through rclpy and Fast DDS as between processes. `recording`:
    'in_process', the recorder takes each message from the node that publishes it
    (GraphNode.record_in_process), or 'dds', it subscribes to every topic like any other node.
    Either way the bag is the same, byte for byte (tested). By default both are 'in_process' for
    an isolated graph, where nothing outside the process can subscribe, and 'dds' when messages
    may come from elsewhere or be watched (`join_network`, `extra_nodes`), so that the bag holds
    everything that was on the topics; in_process then is refused.

    `ros_args` are further ROS arguments (`-p`, `-r`, `--params-file`, ...), after the file's:
    rcl applies them to every node, as `ros2 run` would; `overrides` win over both. Everything is
    checked before ROS starts (parameters.GraphParameters), and `output` too.
    """
    others = [name for name, given in (('join_network', join_network),
                                       ('extra_nodes', extra_nodes)) if given]
    default = 'dds' if others else 'in_process'
    transport = default if transport is None else transport
    recording = default if recording is None else recording
    if transport not in TRANSPORTS:
        raise ValueError(f'transport must be one of {TRANSPORTS}, got {transport!r}')
    if recording not in RECORDINGS:
        raise ValueError(f'recording must be one of {RECORDINGS}, got {recording!r}')
    if transport == 'in_process' and others:
        raise ValueError(
            f"transport='in_process' cuts the graph off from DDS: not with {others[0]}")
    if transport == 'in_process' and recording == 'dds':
        raise ValueError(
            "recording='dds' needs transport='dds': in-process, no message reaches DDS")
    overrides = dict(overrides or {})
    if output is not None:
        overrides.update({'recorder.output': str(output), 'recorder.overwrite': bool(overwrite),
                          'wait_for_recorder': True})
    ros_args = list(ros_args)
    arguments = (['--params-file', str(params_file)] if params_file is not None else []) + ros_args
    _check_remaps(ros_args)
    graph = GraphParameters(arguments, overrides)
    config = graph.config()
    if not config['startup_timeout']:
        # The runner makes every node itself, so a peer that does not come is a fault of the
        # run: the nodes keep a deadline before the first step too (see startup_timeout). On a
        # shared network the plant first gives discovery DISCOVERY_SETTLE to show another graph
        # under the same names; the deadline leaves it that time, so that a later graph's nodes
        # refuse saying why, not that the plant was late.
        settle = DISCOVERY_SETTLE if join_network else 0.0
        overrides['startup_timeout'] = config['peer_timeout'] + settle
        graph = GraphParameters(arguments, overrides)
        config = graph.config()
    if output is not None:
        check_bag_output(output, overwrite)
    with graph_context(arguments, join_network) as context:
        nodes = make_nodes(context, transport, recording, output is not None, leave_out, graph)
        if on_start is not None:  # every check passed: the run starts
            on_start(config)
        if not join_network and 'plant' in nodes:
            nodes['plant'].settle = 0.0  # isolated: no other graph can be on the network
        extras = [make(context) for make in extra_nodes]
        spinner, executor_name = make_executor(context, executor)
        plant = nodes.get('plant')
        finished = Future()

        # In lockstep every node answers every step, so the run ends when all have answered the
        # last. Free-running, a node that falls behind skips what it has passed (the controller
        # takes the newest joint_states), so it may never count the last step: the plant's end
        # is the run's, and the recorder drains what is in flight.
        if config['lockstep'] or plant is None:
            def ends_run():
                return all(n.done for n in nodes.values())
        else:
            def ends_run():
                return plant.done

        # The run's wall time, as GraphNode defines it: the steady clock from the plant's step 0
        # to the end of the run (its last step, a fault, or the signal that stopped it), before
        # what is in flight is drained.
        finished_at = []

        def on_done(_node):
            if not finished.done() and (any(n.fault for n in nodes.values()) or ends_run()):
                finished_at.append(time.monotonic())
                finished.set_result(True)
                recorder = nodes.get('recorder')
                if recorder is not None and plant is not None and not plant.started:
                    # Refused before step 0 (another graph on the network, a missing peer): no
                    # step is in flight, so the recorder's run is over too and it only counts
                    # what comes from outside the graph. Another graph's traffic would
                    # otherwise keep it writing and warning while it drains, seconds on end.
                    recorder.done = True

        for node in list(nodes.values()) + extras:
            if hasattr(node, 'done_callbacks'):
                node.done_callbacks.append(on_done)
            spinner.add_node(node)

        def halt():  # the first signal
            finished_at.append(time.monotonic())
            if plant is not None:
                plant.halt()

        every_second = None
        if progress is not None and plant is not None:
            every_second = partial(_report_progress, progress, plant, config.steps)
        # the last node a step reaches answers what is still in flight
        last = nodes.get('recorder') or (
            nodes.get('controller') if not config['lockstep'] else None)
        with stop_signals() as interrupted:
            stuck = None
            try:
                spin_until(spinner, finished, interrupted, halt, every_second, drain_node=last)
            except ExternalShutdownException:
                pass  # the context was shut down from outside: close the bag like a normal end
            except ExecutorStuck as error:
                stuck = error
            finally:
                began = plant.started_at if plant is not None else None
                wall = 0.0 if began is None else (
                    (finished_at[0] if finished_at else time.monotonic()) - began)
                steps = plant.step_index if plant is not None else 0
                fault = fault_of(nodes)
                signal_name = interrupted[0] if interrupted else ''
                skipped = ({} if config['lockstep'] else
                           {name: nodes[name].skipped_steps()
                            for name in topics.ANSWERS if name in nodes})
                if stuck is not None:  # the stuck callback may still publish: to nobody
                    for node in nodes.values():
                        node.cut_off()
                if 'recorder' in nodes:
                    info = {'wall_time_s': round(wall, 6), 'steps': steps,
                            'sim_time_s': round(steps * config.period_ns / 1e9, 9),
                            'steps_per_second': round(steps / wall, 1) if wall > 0 else None,
                            'real_time_factor': (round(steps * config.period_ns / 1e9 / wall, 4)
                                                 if wall > 0 else None),
                            'executor': executor_name, 'transport': transport,
                            'recording': recording, 'fault': fault, 'interrupted': signal_name,
                            'lockstep': config['lockstep'],
                            'use_sim_time': any(n.get_parameter('use_sim_time').value
                                                for n in nodes.values()),
                            'rejected': {name: n.rejected for name, n in nodes.items()
                                         if n.rejected}}
                    if stuck is not None:
                        info['stuck'] = str(stuck)
                    if not config['lockstep']:
                        info.update(real_time_factor_asked=config['real_time_factor'],
                                    skipped_steps=skipped)
                    nodes['recorder'].finish(info)
                controller = nodes.get('controller')
                final_ote = (float(np.linalg.norm(controller.controller.x1_tilde))
                             if controller else float('nan'))
                everyone = dict(nodes, **{getattr(e, 'node_name', e.get_name()): e
                                          for e in extras})
                result = RunResult(steps, steps * config.period_ns / 1e9, wall, final_ote, fault,
                                   everyone, executor_name, signal_name,
                                   recording if 'recorder' in nodes else '', transport,
                                   skipped, None if config['lockstep'] else
                                   config['real_time_factor'])
                if stuck is not None:
                    abandon(128 + signal.Signals[stuck.signal_name],
                            f'{result.summary()}; {stuck}: exiting')
                for node in list(nodes.values()) + extras:
                    spinner.remove_node(node)
                    node.destroy_node()
                spinner.shutdown()
    return result
