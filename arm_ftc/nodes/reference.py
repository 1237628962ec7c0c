"""The reference node: xd(t_k), xd'(t_k) for every /clock tick."""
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
        self.publisher = self.graph_publisher(JointState, topics.DESIRED_JOINT_STATES)
        self.graph_subscription(Clock, topics.CLOCK, self._on_clock)
        self.wait_for(f"{topics.CLOCK.name} (plant)")

    def _on_clock(self, msg):
        ns = clock_ns(msg)
        # Integer nanoseconds to seconds exactly as the closed loop does it, so both agree to the bit.
        position, velocity = self.reference.evaluate(ns / 1e9)
        self.publisher.publish(self.codec.encode(ns, position, velocity))
        self.answered(f"{topics.CLOCK.name} (plant)")


def main(args=None):
    return run_node(ReferenceNode, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
