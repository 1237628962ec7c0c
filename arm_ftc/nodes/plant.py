"""The plant node: the arm with backlash, and the graph's time master."""
import time

from arm_ftc import topics
from arm_ftc.blocks import make_plant
from arm_ftc.messages import clock_message, codecs, joint_states_codec, MessageError
from arm_ftc.nodes.common import GraphNode, run_node, UNKNOWN_NODE
import numpy as np
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String


# Before step 0 on a network others may share, the time discovery gets to show another graph
# under the same names: this process's own nodes are known at once, another's endpoints and node
# names arrive over the network, and one step published into another graph's topics ends it.
# Fast DDS announces each participant again every 3 s, so one that missed the first
# announcements is known by then.
DISCOVERY_SETTLE = 3.0  # s
# s from the plant's first look at the graph (its first check, once this process's nodes are
# made) within which another graph under the same names counts as there before it: this one
# refuses. One that shows up later was started later and refuses on its side; this plant waits
# for it to leave, then starts. (Discovery slower than this makes both wait, up to their
# startup_timeout: both refuse, and neither ever mixes its steps with the other's.)
FIRST_LOOK = 0.5  # s


class PlantNode(GraphNode):
    """
    The arm with backlash: steps the plant on each tau and publishes the state.

    The plant is `blocks.make_plant`'s, of plant.engine: the model's dynamics under RK4 or
    MuJoCo (core.mujoco_plant); the messages are the same either way.

    It publishes /clock and joint_states for step k at t_k = k h, then waits for tau_k
    (lockstep) or integrates on a wall-clock timer with the latest tau held (lockstep: false).
    Before step 0 it waits until every topic of the graph has its publisher and subscribers
    (and the recorder, with wait_for_recorder), so that no step is published into the void,
    and it refuses to start when another node of a graph node's name publishes on one of them:
    another graph runs on the domain under the same names. Over DDS it gives discovery
    `settle` s (DISCOVERY_SETTLE; the runner sets 0 for an isolated graph) before it decides.
    In lockstep each tau must carry the stamp of the step under way (nodes.stamps).

    It checks every command against controller.torque_bound before applying it and the state it
    reaches against plant.state_bound (`core.plant.Plant.guarded_step`, as the closed loop does); a
    divergence stops the run with that reason before the bad step is applied or published, so a
    bag ends with the last good state. Drive saturation (plant.effort_limit) changes only the
    torque the arm gets: joint_states' effort stays psi, and `saturated_steps` counts the steps
    on which the limit clipped a joint (logged at most once a second).
    """

    node_name = 'plant'
    section = 'plant'

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        cfg = self.config
        self.plant = make_plant(cfg)
        self.step_index = 0
        self.state_bound = cfg['plant.state_bound']
        self.torque_bound = cfg['controller.torque_bound']
        self.saturated_steps = 0
        self.joint_codec = joint_states_codec(cfg.model)
        # A URDF arm's locked and mimic joints follow the controlled ones in joint_states, at
        # their positions, with no effort of their own (NaN), so that a viewer poses the arm.
        extra = self.joint_codec.width - cfg.model.n
        self._whole_state = cfg.model.joint_state if extra else None
        self._no_effort = np.full(extra, np.nan)
        self.command_codec = codecs(cfg.model, self.lockstep)[topics.EFFORT_COMMANDS]
        self.latest_torque = np.zeros(cfg.model.n)
        self.clock_publisher = self.graph_publisher(Clock, topics.CLOCK)
        self.state_publisher = self.graph_publisher(JointState, topics.JOINT_STATES)
        # bound once: the step path runs thousands of times a second
        self._encode_state = self.joint_codec.encode
        self._decode_command = self.command_codec.decode_with_stamp
        self.graph_subscription(Float64MultiArray, topics.EFFORT_COMMANDS, self._on_command)
        # robot_description is served from start-up, as robot_state_publisher serves it: DDS
        # keeps it (transient local) for every reader, the recorder and rviz alike. Step 0 hands
        # the same bytes to this process's in-process readers only (the one-process recorder
        # and bus), so the bag holds it where it always does.
        self.latched_publishers = []
        for topic in topics.latched_topics(cfg.model):
            publisher = self.graph_publisher(String, topic, topics.LATCHED_QOS)
            data = serialize_message(String(data=cfg.model.description))
            publisher.publisher.publish(data)
            publisher.dds = False
            self.latched_publishers.append((publisher, data))
        if cfg['lockstep']:  # each step's tau answers its /clock and joint_states
            self.answered_topics = {topics.CLOCK, topics.JOINT_STATES}
        self.started = False
        self.halted = False
        self._last_progress = self._created = time.monotonic()
        self.settle = DISCOVERY_SETTLE
        self._last_command = None  # when the last command came (free-running)
        self._first_look = None  # when _gather_peers first ran
        self._came_later = None  # whether the other graph seen showed up after FIRST_LOOK
        self._slow_said = False
        self._watchdog = self.wall_timer(0.02, self._check_peers)

    def awaited_inputs(self):
        recorder = ' and the recorder' if self.recorder_readers else ''
        return f"every topic's publisher and subscribers (the graph's nodes{recorder})"

    def steps_made(self):
        return self.step_index

    def skipped_steps(self):
        return None  # the plant makes every step; the others may skip

    def missing_peers(self):
        """Return what the graph's topics still lack (GraphNode.topic_gaps), resolved names."""
        return [gap for topic in topics.TOPICS for gap in self.topic_gaps(topic)]

    def other_graph(self):
        """
        Return why another graph shares this one's topics, or ''.

        Two nodes of one name in one namespace publishing a graph topic (two plants on
        joint_states) are two graphs: lockstep cannot tell their messages apart, since both
        stamp step k alike. On the in-process bus no other graph can reach the topics. None
        while a publisher's node is still unknown (discovered, but not yet its name).
        """
        if self.bus is not None:
            return ''
        namespace = self.get_namespace()
        for topic in topics.TOPICS:
            name = self.resolved(topic)
            infos = self.get_publishers_info_by_topic(name)
            if any(i.node_name == UNKNOWN_NODE for i in infos):
                return None
            same = [i for i in infos
                    if i.node_name == topic.publisher and i.node_namespace == namespace]
            if len(same) > 1:
                node = f"{namespace.rstrip('/')}/{topic.publisher}"
                return (f'{len(same)} nodes named {node} publish {name}: another graph runs on '
                        'this ROS domain under the same names; give each graph its own '
                        'namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')
        return ''

    def _check_peers(self):
        waited = time.monotonic() - self._last_progress
        if not self.started:
            self._gather_peers(waited)
        elif self.done or self.halted:
            return
        elif self.config['lockstep']:
            if waited > self.config['peer_timeout']:
                self.stop(f'plant: waited {waited:.1f} s for {self.awaited_command()} at step '
                          f"{self.step_index} (peer_timeout {self.config['peer_timeout']:g} s)")
        else:
            self._check_free_running()

    def _gather_peers(self, waited):
        """
        Start once every topic has its publisher and subscribers, after `waited` s of waiting.

        Without startup_timeout the plant waits for them without a deadline, as ROS nodes wait
        for their peers, and says every WAIT_LOG_PERIOD what is missing; with it, it stops once
        that has passed, naming what was missing.
        """
        now = time.monotonic()
        if self._first_look is None:
            self._first_look = now
        other = self.other_graph()
        if not other and self.rejected:
            # A command before this plant's step 0 is another graph's step (a graph that came
            # later sends none): that one is under way, so it came first, however late
            # discovery shows its nodes.
            other = (f'a command came on {self.resolved(topics.EFFORT_COMMANDS)} before step 0, '
                     "another graph's: another graph runs on this ROS domain under the same "
                     'names; give each graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')
        if other:
            if self._came_later is None:
                self._came_later = now - self._first_look > FIRST_LOOK
            if not self._came_later or self.rejected:
                self.stop(f'plant: {other}')
                return
            missing = (f'{other}; that graph came after this one, which waits for it to '
                       'leave (it refuses before its first step)')
        else:
            if other == '':
                self._came_later = None  # gone: one that comes next is judged afresh
            missing = self.missing_peers()
            settled = (self.bus is not None
                       or other is not None and now - self._created >= self.settle)
            if not missing and settled:
                self.start()
                return
            missing = ('the graph still lacks ' + '; '.join(missing) if missing else
                       "a publisher on the graph's topics still has no known node (a DDS "
                       'participant outside ROS?)')
        deadline = self.startup_deadline()
        if deadline is not None and waited > deadline:
            self.stop(f'plant: after {waited:.1f} s (startup_timeout {deadline:g} s) {missing}')
        else:
            self.log_waiting(waited, missing)

    def awaited_command(self):
        """Return the plant's input as 'topic (publisher)', its name resolved."""
        return f'{self.resolved(topics.EFFORT_COMMANDS)} ({topics.EFFORT_COMMANDS.publisher})'

    def _check_free_running(self):
        """Stop when no command came for peer_timeout; say once when the plant falls behind."""
        cfg = self.config
        now = time.monotonic()
        waited = now - (self._last_command or self.started_at)
        if waited > cfg['peer_timeout'] + cfg['control_period'] / cfg['real_time_factor']:
            self.stop(f'plant: waited {waited:.1f} s for {self.awaited_command()} at step '
                      f"{self.step_index} (peer_timeout {cfg['peer_timeout']:g} s)")
            return
        factor = self.run_figures()['real_time_factor']
        if not self._slow_said and now - self.started_at > 1.0 and factor is not None and \
                factor < 0.9 * cfg['real_time_factor']:
            self._slow_said = True
            self.get_logger().warning(
                f"cannot keep up with real_time_factor {cfg['real_time_factor']:g}: "
                f'{factor:.2f} after {now - self.started_at:.1f} s, as each step takes longer '
                'than control_period / real_time_factor of wall time; the end line gives '
                'the factor achieved')

    def start(self):
        """Publish step 0 (and start the free-running plant's timer): the peers are there."""
        self.started = True
        self._last_progress = self.started_at = time.monotonic()
        if self.log_run:
            self.get_logger().info(f'every peer is there: step 0 of {self.steps}')
        if not self.config['lockstep']:
            period = self.config['control_period'] / self.config['real_time_factor']
            self._ticks = self.wall_timer(period, self._on_tick)
        for publisher, message in self.latched_publishers:
            publisher.publish(message)
        self._publish_state()

    def _publish_state(self):
        ns = self.step_index * self.period_ns
        self.clock_publisher.send(clock_message(ns))
        plant = self.plant
        if self._whole_state is None:
            message = self._encode_state(ns, plant.q, plant.qd, plant.effort)
        else:
            q, qd = self._whole_state(plant.q, plant.qd)
            message = self._encode_state(
                ns, q, qd, np.concatenate([plant.effort, self._no_effort]))
        self.state_publisher.send(message)

    def progress(self):
        return self.step_index

    def halt(self):
        """Publish no further step: the run is being stopped and its last messages drained."""
        self.halted = True

    def _on_command(self, msg):
        if self.halted:
            return
        try:
            stamp, torque = self._decode_command(msg, topics.EFFORT_COMMANDS.name)
            if self.lockstep and (stamp != self.step_index * self.period_ns
                                  or not self.started or self._done):
                self.check_step(topics.EFFORT_COMMANDS, stamp,
                                self.step_index if self.started and not self._done else None,
                                torque, first=not self.started, unstarted=not self.started)
        except MessageError as error:
            self.reject(error, topics.EFFORT_COMMANDS)
            return
        if not self.lockstep:
            self.latest_torque = torque
            self._last_command = time.monotonic()
            return
        self._advance(torque)

    def _on_tick(self):
        if not self.done and not self.halted:
            self._advance(self.latest_torque)
        if self.done or self.halted:
            # A timer that keeps firing keeps the EventsExecutor from ever falling idle, and
            # only an idle one returns from the timed spins that drain the run (spinning.py).
            self._ticks.cancel()

    def _advance(self, torque):
        k = self.step_index
        plant = self.plant
        psi, reason = plant.guarded_step(
            k, torque, k * self.period_ns / 1e9, (k + 1) * self.period_ns / 1e9,
            torque_bound=self.torque_bound, state_bound=self.state_bound)
        if psi is not None:
            self.step_index = k + 1
            self._last_progress = time.monotonic()
            if self.debug:
                self.get_logger().debug(f'step {k} of {self.steps} made, tau {torque.tolist()}')
            if plant.effort_limit is not None and plant.saturated.any():
                self.saturated_steps += 1
                joints = ', '.join(
                    n for n, s in zip(self.plant.model.joint_names, self.plant.saturated) if s)
                self.get_logger().warning(
                    f'effort limit clips {joints} (step {k}; {self.saturated_steps} steps so far)',
                    throttle_duration_sec=1.0, throttle_time_source_type=self.steady_clock)
        if reason:
            self.stop(f'plant: {reason}')
        elif self.step_index >= self.steps:
            self.done = True
        else:
            self._publish_state()


def main(args=None):
    return run_node(PlantNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
