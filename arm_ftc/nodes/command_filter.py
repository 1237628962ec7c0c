"""
The command filter node: Levant's differentiator (15) on alpha1, one answer per step.

The filter has a direct feedthrough: its output x2c' = l1 at t_k depends on alpha1_k itself,
while its state (phi1, phi2) at t_k depends only on the inputs before. So the node answers
alpha1_k with the state at t_k+1 (command_filter/state, integrated with alpha1_k held), and the
controller evaluates the output map on it with alpha1_k+1 (CommandFilter.output_from, the same
function this node's CommandFilter uses, so the numbers are the same to the bit). The state is
there before the controller needs it: the filter integrates while the plant steps, and a step
makes one round trip, controller -> plant -> controller, instead of two. Step 0's state is the
filter's initial one, which the controller builds from the same parameters.

The node also sends x2c, x2c' of step k (command_filter/output), for the bag and for any other
reader: the filter's output as (15) defines it, read as command_filter.x2c_dot_sample says.
"""
from arm_ftc import topics
from arm_ftc.blocks import make_command_filter
from arm_ftc.messages import codecs, MessageError
from arm_ftc.nodes.common import GraphNode, run_node
from std_msgs.msg import Float64MultiArray

AWAIT_INPUT = f'{topics.FILTER_INPUT.name} ({topics.FILTER_INPUT.publisher})'


class CommandFilterNode(GraphNode):
    """The command filter (15): answers each alpha1 with its next state and the step's output."""

    node_name = 'command_filter'
    section = 'command_filter'

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.filter = make_command_filter(self.config)
        table = codecs(self.config.model, self.lockstep)
        self.input_codec = table[topics.FILTER_INPUT]
        self.state_out = (self.graph_publisher(Float64MultiArray, topics.FILTER_STATE),
                          table[topics.FILTER_STATE])
        self.output_out = (self.graph_publisher(Float64MultiArray, topics.FILTER_OUTPUT),
                           table[topics.FILTER_OUTPUT])
        # bound once: the step path runs thousands of times a second
        self._encode_state, self._encode_output = (self.state_out[1].encode,
                                                   self.output_out[1].encode)
        self.graph_subscription(Float64MultiArray, topics.FILTER_INPUT, self._on_input)
        self.wait_for(AWAIT_INPUT)

    def sim_time_ns(self):
        """Return None when free-running: the filter cannot tell which steps its inputs are of."""
        return super().sim_time_ns() if self.config['lockstep'] else None

    def _on_input(self, msg):
        answered = self.steps_answered
        try:
            stamp, alpha1 = self.input_codec.decode_with_stamp(msg, topics.FILTER_INPUT.name)
            if self.lockstep and (stamp != answered * self.period_ns or self._done):
                self.check_step(topics.FILTER_INPUT, stamp,
                                answered if not self._done else None, alpha1)
        except MessageError as error:
            self.reject(error, topics.FILTER_INPUT)
            return
        x2c, x2c_dot = self.filter.step(alpha1)
        # Both answers carry the stamp of the alpha1 they answer: they are step k's in the bag.
        self.state_out[0].send(self._encode_state(*self.filter.state, stamp_ns=stamp))
        self.output_out[0].send(self._encode_output(x2c, x2c_dot, stamp_ns=stamp))
        self.answered(AWAIT_INPUT)


def main(args=None):
    return run_node(CommandFilterNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
