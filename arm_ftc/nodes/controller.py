"""The controller node: alpha1 out to the filter, then tau out to the plant, per step."""
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm_ftc import topics
from arm_ftc.blocks import make_controller
from arm_ftc.messages import JointStateCodec, MessageError, codecs
from arm_ftc.nodes.common import GraphNode, run_node


class ControllerNode(GraphNode):
    """Waits for joint_states and desired_joint_states of the same stamp, publishes alpha1, waits
    for the filter's x2c, x2c', then publishes tau, theta^ and its state for that step."""

    node_name = "controller"
    section = "controller"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        cfg = self.config
        self.controller = make_controller(cfg)
        self.joint_codec = JointStateCodec(cfg.model.joint_names)
        table = codecs(cfg.model)
        self.codec = {topic: table[topic] for topic in (topics.FILTER_INPUT, topics.FILTER_OUTPUT,
                      topics.EFFORT_COMMANDS, topics.PARAMETER_ESTIMATES, topics.CONTROLLER_STATE)}
        self.publishers_ = {topic: self.graph_publisher(Float64MultiArray, topic)
                            for topic in (topics.FILTER_INPUT, topics.EFFORT_COMMANDS,
                                          topics.PARAMETER_ESTIMATES, topics.CONTROLLER_STATE)}
        self.graph_subscription(JointState, topics.JOINT_STATES, self._on_joint_states)
        self.graph_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_desired)
        self.graph_subscription(Float64MultiArray, topics.FILTER_OUTPUT, self._on_filter)
        self.measured = None  # (stamp, q, q')
        self.desired = None   # (stamp, xd, xd')
        self.pending = None   # the step waiting for the filter: (q, q', alpha1, theta^, xi1)
        self._wait_for_inputs()

    def _wait_for_inputs(self):
        missing = [f"{topic.name} ({topic.publisher})" for topic, have in
                   ((topics.JOINT_STATES, self.measured), (topics.DESIRED_JOINT_STATES, self.desired))
                   if have is None]
        self.wait_for(" and ".join(missing) or "matching stamps on joint_states and desired_joint_states")

    def _on_joint_states(self, msg):
        try:
            stamp, q, qd, _ = self.joint_codec.decode(msg, topics.JOINT_STATES.name)
        except MessageError as error:
            self.reject(error)
            return
        self.measured = (stamp, q, qd)
        self._try_virtual_control()
        if self.pending is None:
            self._wait_for_inputs()

    def _on_desired(self, msg):
        try:
            stamp, xd, xd_dot, _ = self.joint_codec.decode(msg, topics.DESIRED_JOINT_STATES.name)
        except MessageError as error:
            self.reject(error)
            return
        self.desired = (stamp, xd, xd_dot)
        self._try_virtual_control()
        if self.pending is None:
            self._wait_for_inputs()

    def _try_virtual_control(self):
        if self.pending is not None or self.measured is None or self.desired is None:
            return
        if self.measured[0] != self.desired[0]:
            return  # the other input of this stamp is still on its way
        (_, q, qd), (_, xd, xd_dot) = self.measured, self.desired
        self.measured = self.desired = None
        theta_hat, xi1 = self.controller.theta_hat, self.controller.xi1
        alpha1 = self.controller.virtual_control(q, xd, xd_dot)
        self.pending = (q, qd, alpha1, theta_hat, xi1)
        self.wait_for(f"{topics.FILTER_OUTPUT.name} (command_filter)")
        self.publishers_[topics.FILTER_INPUT].publish(self.codec[topics.FILTER_INPUT].encode(alpha1))

    def _on_filter(self, msg):
        try:
            x2c, x2c_dot = self.codec[topics.FILTER_OUTPUT].decode(msg, topics.FILTER_OUTPUT.name)
        except MessageError as error:
            self.reject(error)
            return
        if self.pending is None:
            self.stop("controller: a command filter output arrived with no step waiting for it")
            return
        q, qd, alpha1, theta_hat, xi1 = self.pending
        self.pending = None
        c = self.controller
        tau = c.step(q, qd, alpha1, x2c, x2c_dot)
        self.publishers_[topics.EFFORT_COMMANDS].publish(self.codec[topics.EFFORT_COMMANDS].encode(tau))
        self.publishers_[topics.PARAMETER_ESTIMATES].publish(
            self.codec[topics.PARAMETER_ESTIMATES].encode(theta_hat))
        self.publishers_[topics.CONTROLLER_STATE].publish(
            self.codec[topics.CONTROLLER_STATE].encode(c.x1_tilde, c.v1, c.v2, xi1))
        self.steps_answered += 1
        if self.steps_answered >= self.config.steps:
            self.done = True
        else:
            self._try_virtual_control()
            if self.pending is None:
                self._wait_for_inputs()


def main(args=None):
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
