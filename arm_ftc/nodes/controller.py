"""The controller node: per step, tau out to the plant and alpha1 out to the filter."""
from collections import deque

from arm_ftc import topics
from arm_ftc.blocks import make_command_filter, make_controller
from arm_ftc.messages import codecs, joint_states_codec, MessageError
from arm_ftc.nodes.common import GraphNode, run_node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

AWAIT_FILTER = f'{topics.FILTER_STATE.name} ({topics.FILTER_STATE.publisher})'
_MEASURED = f'{topics.JOINT_STATES.name} ({topics.JOINT_STATES.publisher})'
_DESIRED = f'{topics.DESIRED_JOINT_STATES.name} ({topics.DESIRED_JOINT_STATES.publisher})'
AWAIT_INPUTS = {  # what the step waits for, by (have joint_states, have desired_joint_states)
    (False, False): f'{_MEASURED} and {_DESIRED}',
    (False, True): _MEASURED,
    (True, False): _DESIRED,
    (True, True): 'matching stamps on joint_states and desired_joint_states',
}


class ControllerNode(GraphNode):
    """
    The adaptive finite-time backstepping controller: tau and alpha1 for every step.

    It waits for joint_states and desired_joint_states of the same stamp, computes alpha1, reads
    the command filter's output from its state at t_k (the filter's answer to alpha1_k-1; at
    k = 0 its initial state), then publishes tau, alpha1, theta^ and its state for that step.

    The filter's output map is evaluated here (CommandFilter.output_from, see
    nodes/command_filter.py): it needs alpha1_k, which is computed here, so waiting for the
    filter node to apply it would cost every step a round trip.

    In lockstep each input must carry the stamp of the step it is for (nodes.stamps):
    joint_states the step under way's, desired_joint_states and command_filter/state the next
    of their own sequence (the reference answers a step ahead; the filter's state for step k is
    its answer to alpha1_k-1, stamped t_k-1). Its outputs carry the step's stamp.
    """

    node_name = 'controller'
    section = 'controller'

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        cfg = self.config
        self.controller = make_controller(cfg)
        # its state is never advanced: the filter node does that
        self.output_map = make_command_filter(cfg)
        self.joint_codec = joint_states_codec(cfg.model)
        table = codecs(cfg.model, self.lockstep)
        self.filter_state_codec = table[topics.FILTER_STATE]
        # (publisher, codec) per output, looked up once: the step path runs thousands of times a
        # second
        self.tau_out, self.alpha1_out, self.estimate_out, self.state_out = (
            (self.graph_publisher(Float64MultiArray, topic), table[topic])
            for topic in (topics.EFFORT_COMMANDS, topics.FILTER_INPUT, topics.PARAMETER_ESTIMATES,
                          topics.CONTROLLER_STATE))
        # bound once, per output: its publisher and its codec's encode
        self._tau_out, self._alpha1_out, self._estimate_out, self._state_out = (
            (publisher, codec.encode) for publisher, codec in (
                self.tau_out, self.alpha1_out, self.estimate_out, self.state_out))
        self._decode_joint_states = self.joint_codec.decode
        self._virtual_control, self._output_from = (self.controller.virtual_control,
                                                    self.output_map.output_from)
        self.graph_subscription(JointState, topics.JOINT_STATES, self._on_joint_states)
        self.graph_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_desired)
        self.graph_subscription(Float64MultiArray, topics.FILTER_STATE, self._on_filter_state)
        self.measured = None   # (stamp, q, q')
        # (stamp, xd, xd') in stamp order: the reference sends each step's a step ahead, and in a
        # free-running graph (lockstep: false) it may run further ahead of joint_states; bounded,
        # so a stalled controller keeps only the latest.
        self.desired = deque(maxlen=16)
        # the step waiting for the filter's state: (stamp, q, q', alpha1, theta^, xi1)
        self.pending = None
        self.filter_states = deque([self.output_map.state])  # (phi1, phi2) at t_k, in step order
        self.held_alpha1 = None  # alpha1 of the last step: held_input reads x2c' with it
        # in lockstep, the steps of the next desired_joint_states and command_filter/state
        self.desired_step = self.filter_step = 0
        self.states_received = 0
        self.slow_said = False  # free-running: whether it said it cannot keep up
        self.step_stamp = None  # the stamp of the step under way
        self.last_stamp = (self.steps - 1) * self.period_ns  # the run's last step
        if cfg['lockstep']:
            # The node is done once the filter answered the last alpha1 (with its last state),
            # so at exit only the recorder is waited for on alpha1, not the filter, which in
            # turn waits for this node: the exits cascade instead of waiting out heartbeats.
            self.answered_topics = {topics.FILTER_INPUT}
        self._wait_for_inputs()

    def _wait_for_inputs(self):
        self.wait_for(AWAIT_INPUTS[self.measured is not None, bool(self.desired)])

    def _on_joint_states(self, msg):
        try:
            stamp, q, qd, _ = self._decode_joint_states(msg, topics.JOINT_STATES.name,
                                                        want_effort=False)
            if self.lockstep:
                # the step under way's, unless it has one (held, or in its torque's making)
                free = (self.measured is None and self.pending is None
                        and self.steps_answered < self.steps)
                if not free or stamp != self.steps_answered * self.period_ns:
                    self.check_step(topics.JOINT_STATES, stamp,
                                    self.steps_answered if free else None, q)
        except MessageError as error:
            self.reject(error, topics.JOINT_STATES)
            return
        self.states_received += 1
        if self.measured is not None and not self.slow_said and not self.lockstep:
            self.slow_said = True
            self.get_logger().warning(
                'cannot keep up with the plant at real_time_factor '
                f"{self.config['real_time_factor']:g}: the joint state of step "
                f'{self.measured[0] // self.period_ns} was passed by a newer one before it was '
                'answered; the end line counts the skipped steps')
        self.measured = (stamp, q, qd)
        self._try_virtual_control()

    def _on_desired(self, msg):
        try:
            stamp, xd, xd_dot, _ = self._decode_joint_states(
                msg, topics.DESIRED_JOINT_STATES.name)
            if self.lockstep:
                step = self.desired_step
                if step >= self.steps or stamp != step * self.period_ns:
                    self.check_step(topics.DESIRED_JOINT_STATES, stamp,
                                    step if step < self.steps else None, xd)
                self.desired_step = step + 1
        except MessageError as error:
            self.reject(error, topics.DESIRED_JOINT_STATES)
            return
        self.desired.append((stamp, xd, xd_dot))
        if self.pending is None:
            if self.measured is None:
                self.wait_for(_MEASURED)  # as _try_virtual_control says it, in short
            else:
                self._try_virtual_control()

    def _try_virtual_control(self):
        """Start the step if both inputs of one stamp are here; else say what is awaited."""
        if self.pending is not None:
            return
        if self.measured is None:
            self._wait_for_inputs()
            return
        stamp, desired = self.measured[0], self.desired
        while desired and desired[0][0] < stamp:
            desired.popleft()  # a step the state has passed (free-running graph only)
        if not desired or desired[0][0] != stamp:
            self._wait_for_inputs()  # the other input of this stamp is still on its way
            return
        (_, q, qd), (_, xd, xd_dot) = self.measured, desired.popleft()
        self.measured = None
        self.step_stamp = stamp
        theta_hat, xi1 = self.controller.theta_hat, self.controller.xi1
        alpha1 = self._virtual_control(q, xd, xd_dot)
        self.pending = (stamp, q, qd, alpha1, theta_hat, xi1)
        if self.filter_states:
            self._torque()
        else:
            self.wait_for(AWAIT_FILTER)

    def _on_filter_state(self, msg):
        try:
            stamp, state = self.filter_state_codec.decode_with_stamp(
                msg, topics.FILTER_STATE.name)
            if self.lockstep:
                step = self.filter_step
                if step >= self.steps or stamp != step * self.period_ns:
                    self.check_step(topics.FILTER_STATE, stamp,
                                    step if step < self.steps else None, state)
                self.filter_step = step + 1
        except MessageError as error:
            self.reject(error, topics.FILTER_STATE)
            return
        if self.steps_answered >= self.steps:
            self.done = True  # the filter's answer to the last alpha1
            return
        if self.pending is None and self.filter_states:
            # The filter answers each alpha1 once: a second state with no alpha1 sent is no
            # state of this graph's (another graph at the same step stamps its states alike).
            self.stop('controller: a command filter state arrived two steps ahead of the step '
                      "it is for, so from outside the graph: another graph on this graph's "
                      'topics, or a probe; give each graph its own namespace (-r __ns:=/arm2) '
                      'or ROS_DOMAIN_ID')
            return
        self.filter_states.append((state[0], state[1]))  # (phi1, phi2)
        if self.pending is not None:
            self._torque()

    def _torque(self):
        stamp, q, qd, alpha1, theta_hat, xi1 = self.pending
        self.pending = None
        x2c, x2c_dot = self._output_from(self.filter_states.popleft(), alpha1, self.held_alpha1)
        self.held_alpha1 = alpha1
        c = self.controller
        tau = c.step(q, qd, alpha1, x2c, x2c_dot)
        # tau first: the plant waits for it, while alpha1 is needed only at the next step
        publisher, encode = self._tau_out
        publisher.send(encode(tau, stamp_ns=stamp))
        publisher, encode = self._alpha1_out
        publisher.send(encode(alpha1, stamp_ns=stamp))
        publisher, encode = self._estimate_out
        publisher.send(encode(theta_hat, stamp_ns=stamp))
        publisher, encode = self._state_out
        publisher.send(encode(c.x1_tilde, c.v1, c.v2, xi1, stamp_ns=stamp))
        self.steps_answered += 1
        if self.debug:
            self.get_logger().debug(f'step {stamp // self.period_ns} of {self.steps} answered '
                                    f'(joint_states, desired_joint_states and the filter state '
                                    f'of stamp {stamp} ns matched): tau {tau.tolist()}')
        if self.steps_answered >= self.steps:
            self.wait_for(AWAIT_FILTER)  # its answer to the last alpha1: then done
        elif self.step_stamp == self.last_stamp and not self.lockstep:
            self.done = True  # free-running, the steps skipped before the last are not made up
        elif self.measured is None:  # as _try_virtual_control says it (lockstep: always)
            self.wait_for(AWAIT_INPUTS[False, bool(self.desired)])
        else:
            self._try_virtual_control()

    def sim_time_ns(self):
        """Return the end of the last step answered: free-running, steps skipped lie before."""
        return 0 if self.step_stamp is None else self.step_stamp + self.period_ns

    def skipped_steps(self):
        """Return the joint states the controller never answered (a newer one passed them)."""
        return self.states_received - self.steps_answered


def main(args=None):
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
