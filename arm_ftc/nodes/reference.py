"""
The reference node: xd, xd' a step ahead of /clock.

The reference is a function of time alone and time advances by h a step, so the node answers
/clock at t_k with step k+1's xd(t_k + h), xd'(t_k + h) (and, at k = 0, with step 0's first):
the controller finds each step's reference waiting when joint_states arrive, and the reference
is off a step's critical path (controller -> plant -> controller, nodes/command_filter.py),
which is what a graph across processes pays for (`arm-ftc bench`). The values are the ones the
closed loop uses, to the bit: t_k + h is taken in integer nanoseconds, (k + 1) h, as there.
"""
from arm_ftc import topics
from arm_ftc.blocks import make_reference
from arm_ftc.messages import decode_clock, JointStateCodec, MessageError
from arm_ftc.nodes.common import GraphNode, run_node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

AWAIT_CLOCK = f'{topics.CLOCK.name} ({topics.CLOCK.publisher})'


class ReferenceNode(GraphNode):
    """The reference trajectory: answers /clock at t_k with xd, xd' of step k+1."""

    node_name = 'reference'
    section = 'reference'

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.reference = make_reference(self.config)
        self.codec = JointStateCodec(self.config.model.joint_names)
        self.publisher = self.graph_publisher(JointState, topics.DESIRED_JOINT_STATES)
        # bound once: the step path runs thousands of times a second
        self._evaluate, self._encode = self.reference.evaluate, self.codec.encode
        self.graph_subscription(Clock, topics.CLOCK, self._on_clock)
        self.wait_for(AWAIT_CLOCK)

    def _on_clock(self, msg):
        answered = self.steps_answered
        try:
            ns = decode_clock(msg, topics.CLOCK.name)
            if self.lockstep and (ns != answered * self.period_ns or self._done):
                self.check_step(topics.CLOCK, ns, answered if not self._done else None)
        except MessageError as error:
            self.reject(error, topics.CLOCK)
            return
        if answered == 0:
            self._publish(ns)
        if answered + 1 < self.steps:
            self._publish(ns + self.period_ns)
        self.answered(AWAIT_CLOCK)

    def _publish(self, ns):
        # Integer nanoseconds to seconds exactly as the closed loop does it, so both agree to the
        # bit.
        position, velocity = self._evaluate(ns / 1e9)
        self.publisher.send(self._encode(ns, position, velocity))


def main(args=None):
    return run_node(ReferenceNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
