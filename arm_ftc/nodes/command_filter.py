"""The command filter node: Levant's differentiator (15) on alpha1, one answer per step.

With command_filter.x2c_dot_sample: new_input the output of step k needs alpha1_k, so the node
answers each alpha1_k with step k's output. With held_input the output of step k+1 is known once
alpha1_k is in, so the node sends it then (and step 0's first): the filter works while the
plant steps, and the controller finds x2c, x2c' waiting instead of a round trip per step.
"""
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
        self.ahead = self.config["command_filter.x2c_dot_sample"] == "held_input"
        self.graph_subscription(Float64MultiArray, topics.FILTER_INPUT, self._on_input)
        self.wait_for(f"{topics.FILTER_INPUT.name} (controller)")

    def _on_input(self, msg):
        try:
            alpha1 = self.input_codec.decode(msg, topics.FILTER_INPUT.name)
        except MessageError as error:
            self.reject(error)
            return
        x2c, x2c_dot = self.filter.step(alpha1)
        k = self.steps_answered
        if not self.ahead or k == 0:
            self.publisher.publish(self.output_codec.encode(x2c, x2c_dot))
        if self.ahead and k + 1 < self.steps:
            self.publisher.publish(self.output_codec.encode(*self.filter.next_output()))
        self.answered(f"{topics.FILTER_INPUT.name} (controller)")


def main(args=None):
    return run_node(CommandFilterNode, args)


if __name__ == "__main__":
    import sys
    sys.exit(main())
