"""The command filter node: Levant's differentiator (15) on alpha1, one answer per input."""
from std_msgs.msg import Float64MultiArray

from arm_ftc import topics
from arm_ftc.blocks import make_command_filter
from arm_ftc.messages import MessageError, codecs
from arm_ftc.nodes.common import GraphNode, run_node


class CommandFilterNode(GraphNode):
    node_name = "command_filter"
    section = "command_filter"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.filter = make_command_filter(self.config)
        table = codecs(self.config.model)
        self.input_codec, self.output_codec = table[topics.FILTER_INPUT], table[topics.FILTER_OUTPUT]
        self.publisher = self.graph_publisher(Float64MultiArray, topics.FILTER_OUTPUT)
        self.graph_subscription(Float64MultiArray, topics.FILTER_INPUT, self._on_input)
        self.wait_for(f"{topics.FILTER_INPUT.name} (controller)")

    def _on_input(self, msg):
        try:
            alpha1 = self.input_codec.decode(msg, topics.FILTER_INPUT.name)
        except MessageError as error:
            self.reject(error)
            return
        x2c, x2c_dot = self.filter.step(alpha1)
        self.publisher.publish(self.output_codec.encode(x2c, x2c_dot))
        self.answered(f"{topics.FILTER_INPUT.name} (controller)")


def main(args=None):
    return run_node(CommandFilterNode, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
