"""The controller node: alpha1 out to the filter, then tau out to the plant, per step."""
from collections import deque

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm_ftc import topics
from arm_ftc.blocks import make_controller
from arm_ftc.messages import JointStateCodec, MessageError, codecs
from arm_ftc.nodes.common import GraphNode, run_node

AWAIT_FILTER = f"{topics.FILTER_OUTPUT.name} ({topics.FILTER_OUTPUT.publisher})"
AWAIT_INPUTS = {  # what the step waits for, by (have joint_states, have desired_joint_states)
    (False, False): f"{topics.JOINT_STATES.name} ({topics.JOINT_STATES.publisher}) and "
                    f"{topics.DESIRED_JOINT_STATES.name} ({topics.DESIRED_JOINT_STATES.publisher})",
    (False, True): f"{topics.JOINT_STATES.name} ({topics.JOINT_STATES.publisher})",
    (True, False): f"{topics.DESIRED_JOINT_STATES.name} ({topics.DESIRED_JOINT_STATES.publisher})",
    (True, True): "matching stamps on joint_states and desired_joint_states",
}


class ControllerNode(GraphNode):
    """Waits for joint_states and desired_joint_states of the same stamp, publishes alpha1, takes
    the filter's x2c, x2c' for the step, then publishes tau, theta^ and its state for that step.

    The i-th filter output belongs to step i. It comes after alpha1_i (x2c_dot_sample
    new_input), or a step ahead, from alpha1_i-1 (held_input; step 0's after alpha1_0)."""

    node_name = "controller"
    section = "controller"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        cfg = self.config
        self.controller = make_controller(cfg)
        self.joint_codec = JointStateCodec(cfg.model.joint_names)
        table = codecs(cfg.model)
        self.filter_codec = table[topics.FILTER_OUTPUT]
        # (publisher, codec) per output, looked up once: the step path runs thousands of times a second
        self.alpha1_out, self.tau_out, self.estimate_out, self.state_out = (
            (self.graph_publisher(Float64MultiArray, topic), table[topic])
            for topic in (topics.FILTER_INPUT, topics.EFFORT_COMMANDS, topics.PARAMETER_ESTIMATES,
                          topics.CONTROLLER_STATE))
        self.graph_subscription(JointState, topics.JOINT_STATES, self._on_joint_states)
        self.graph_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_desired)
        self.graph_subscription(Float64MultiArray, topics.FILTER_OUTPUT, self._on_filter)
        self.measured = None   # (stamp, q, q')
        # (stamp, xd, xd') in stamp order: in a free-running graph (lockstep: false) the
        # reference's may run ahead of joint_states; bounded, so a stalled controller keeps
        # only the latest.
        self.desired = deque(maxlen=16)
        self.pending = None   # the step waiting for the filter: (q, q', alpha1, theta^, xi1)
        self.filter_outputs = deque()  # (x2c, x2c') not yet used, in step order
        self.ahead = cfg["command_filter.x2c_dot_sample"] == "held_input"
        if cfg["lockstep"]:
            # The filter's output answered every alpha1 but the last (held_input), which only
            # the recorder needs: the run is over when the filter would use it.
            self.answered_topics = {topics.FILTER_INPUT}
        self._wait_for_inputs()

    def _wait_for_inputs(self):
        self.wait_for(AWAIT_INPUTS[self.measured is not None, bool(self.desired)])

    def _on_joint_states(self, msg):
        try:
            stamp, q, qd, _ = self.joint_codec.decode(msg, topics.JOINT_STATES.name)
        except MessageError as error:
            self.reject(error)
            return
        self.measured = (stamp, q, qd)
        self._try_virtual_control()

    def _on_desired(self, msg):
        try:
            stamp, xd, xd_dot, _ = self.joint_codec.decode(msg, topics.DESIRED_JOINT_STATES.name)
        except MessageError as error:
            self.reject(error)
            return
        self.desired.append((stamp, xd, xd_dot))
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
        theta_hat, xi1 = self.controller.theta_hat, self.controller.xi1
        alpha1 = self.controller.virtual_control(q, xd, xd_dot)
        self.pending = (q, qd, alpha1, theta_hat, xi1)
        publisher, codec = self.alpha1_out
        publisher.publish(codec.encode(alpha1))
        if self.filter_outputs:
            self._torque(*self.filter_outputs.popleft())
        else:
            self.wait_for(AWAIT_FILTER)

    def _on_filter(self, msg):
        try:
            x2c, x2c_dot = self.filter_codec.decode(msg, topics.FILTER_OUTPUT.name)
        except MessageError as error:
            self.reject(error)
            return
        if self.pending is not None:
            self._torque(x2c, x2c_dot)
        elif self.ahead and not self.filter_outputs:
            self.filter_outputs.append((x2c, x2c_dot))  # the next step's, sent a step ahead
        else:
            self.stop("controller: a command filter output arrived with no step waiting for it")

    def _torque(self, x2c, x2c_dot):
        q, qd, alpha1, theta_hat, xi1 = self.pending
        self.pending = None
        c = self.controller
        tau = c.step(q, qd, alpha1, x2c, x2c_dot)
        for (publisher, codec), rows in ((self.tau_out, (tau,)), (self.estimate_out, (theta_hat,)),
                                         (self.state_out, (c.x1_tilde, c.v1, c.v2, xi1))):
            publisher.publish(codec.encode(*rows))
        self.steps_answered += 1
        if self.steps_answered >= self.steps:
            self.done = True
        else:
            self._try_virtual_control()


def main(args=None):
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
