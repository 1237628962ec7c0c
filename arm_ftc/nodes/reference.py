"""The reference node: xd(t), xd'(t) for the graph's steps, one step ahead of /clock.

The reference is open loop, so on /clock t_k it publishes the desired state of step k+1 (and on
the first tick, t_0, also that of step 0): the controller then has step k+1's reference before
the plant's joint_states of step k+1 arrive, and the reference is off the critical path of every
step but the first (one hop fewer of five, measured in `arm-ftc bench`). Nothing is published
beyond the run's last step, so every topic of a bag has one message per step.
"""
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from arm_ftc import topics
from arm_ftc.blocks import make_reference
from arm_ftc.messages import JointStateCodec, clock_ns
from arm_ftc.nodes.common import GraphNode, run_node


class ReferenceNode(GraphNode):
    node_name = "reference"
    section = "reference"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.reference = make_reference(self.config)
        self.codec = JointStateCodec(self.config.model.joint_names)
        self.period_ns, self.steps = self.config.period_ns, self.config.steps
        self.published = 0  # steps whose desired state is out
        self.publisher = self.graph_publisher(JointState, topics.DESIRED_JOINT_STATES)
        self.graph_subscription(Clock, topics.CLOCK, self._on_clock)
        self.wait_for(f"{topics.CLOCK.name} (plant)")

    def _publish(self, ns):
        # Integer nanoseconds to seconds exactly as the closed loop does it, so both agree to the bit.
        position, velocity = self.reference.evaluate(ns / 1e9)
        self.publisher.publish(self.codec.encode(ns, position, velocity))
        self.published += 1

    def _on_clock(self, msg):
        ns = clock_ns(msg)
        if self.published == 0:
            self._publish(ns)
        if self.published < self.steps:
            self._publish(ns + self.period_ns)
        self.answered(f"{topics.CLOCK.name} (plant)")


def main(args=None):
    return run_node(ReferenceNode, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
