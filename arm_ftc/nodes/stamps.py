"""
Which step a message of the graph belongs to: the check every lockstep input gets.

In lockstep every message carries the stamp t_k = k h of its step (arm_ftc.messages), and on
each topic the graph's one publisher sends steps 0, 1, 2, ... in order, one message each. So a
node knows, per input topic, the step it waits for, and a message stamped otherwise is not the
graph's: a message from outside the graph (another graph on the same topics, a probe), or one
for a step already answered. It is rejected, counted and, in lockstep, ends the run as a fault
that names the topic and what arrived; it is never used, so it cannot shift the steps after it.
The recorder files each message under the step its stamp names the same way (`RecorderNode`).

rclpy passes a subscription no publisher identity (its MessageInfo has none, and the
EventsExecutor passes none), so the stamp is what identifies a message's step.
"""
from arm_ftc import topics
from arm_ftc.messages import (
    CLOCK_LENGTH,
    clock_ns,
    codecs,
    format_stamp,
    joint_states_codec,
    JointStateCodec,
    MessageError,
)
import numpy as np


def step_of(stamp_ns, period_ns):
    """Return the step a stamp names, or None if it is no step's (negative, between steps)."""
    step, rest = divmod(stamp_ns, period_ns)
    return step if rest == 0 and step >= 0 else None


def check_step(topic, stamp_ns, awaited, period_ns, steps, values=None, first=False,
               unstarted=False):
    """
    Raise MessageError unless a message stamped `stamp_ns` on `topic` is for step `awaited`.

    `awaited` is None when the node waits for no message on the topic (before its first step
    came, or after the last). `first`: the node has taken no input yet, so a message for a
    later step is another graph's. `unstarted`: the node publishes the graph's first step and
    has not (the plant before step 0), so any message is another graph's. `values`, what the
    message carried, go into the error.
    """
    step = step_of(stamp_ns, period_ns)
    if step is not None and step == awaited:
        return
    arrived = f'{topic}: a message stamped {format_stamp(stamp_ns)} s'
    if values is not None:
        arrived += f' ({_show(values)})'
    if awaited is not None:
        arrived += f' at step {awaited}'
    if unstarted or first and step != 0:
        why = ("before this graph's first step: another graph publishes on this graph's "
               'topics; give each graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')
    elif step is None or step >= steps:
        # our plant stamps no other: the message came from outside the graph
        why = (f'no step of this run (steps 0 to {steps - 1}, h = {period_ns / 1e9:g} s), so '
               "from outside the graph: another graph on this graph's topics, or a probe; give "
               'each graph its own namespace (-r __ns:=/arm2) or ROS_DOMAIN_ID')
    elif awaited is None:
        why = (f'for step {step}, while none is awaited (a duplicate, or one from outside the '
               'graph)')
    elif step < awaited:
        why = (f'for step {step}, which had its message already (a duplicate, or one from '
               'outside the graph)')
    else:
        why = f'for step {step}, ahead of step {awaited}'
    raise MessageError(f'{arrived}: {why}')


def _show(values):
    """Return the numbers of a message briefly, for an error line."""
    flat = np.asarray(values, dtype=float).ravel().tolist()
    text = ', '.join(f'{v:.6g}' for v in flat[:6])
    return f"[{text}{', ...' if len(flat) > 6 else ''}]"


class Filing:
    """
    Tell the recorder whether a message is its topic's next step's, or why it is no step's.

    The recorder files a message under a step only if it is in the graph's own layout for its
    topic (every sample of a topic in a bag then has one layout, so the bag reads back as arrays)
    and, in lockstep, if its stamp names the next step of that topic: on each topic the graph
    sends steps 0, 1, 2, ... in order, so a message for any other step is not the graph's. The
    recorder keeps such a message apart (RecorderNode), so it never takes a step's place.
    """

    def __init__(self, model, lockstep, period_ns, steps, names):
        """`names`: {bag topic name: Topic}, the names the recorder subscribed to."""
        self.lockstep, self.period_ns, self.steps = lockstep, period_ns, steps
        arrays = codecs(model, lockstep)
        joint_states, desired = joint_states_codec(model), JointStateCodec(model.joint_names)
        readers = {
            topics.CLOCK: lambda data: clock_ns(data) if len(data) == CLOCK_LENGTH else None,
            topics.JOINT_STATES: lambda data: joint_states.stamp_of(data, True),
            topics.DESIRED_JOINT_STATES: lambda data: desired.stamp_of(data, False),
        }
        readers.update({topic: codec.stamp_of for topic, codec in arrays.items()})
        self._stamp_of = {name: readers[topic] for name, topic in names.items()}

    def reason(self, name, data, step):
        """Return '' if `data` on topic `name` is step `step`'s message, else why it is not."""
        stamp = self._stamp_of[name](data)
        if stamp is None:
            return f'{name}: a message of {len(data)} bytes not in the layout the graph sends'
        if not self.lockstep or stamp == step * self.period_ns:
            return ''
        found = step_of(stamp, self.period_ns)
        what = f'{name}: a message stamped {format_stamp(stamp)} s'
        if found is None or found >= self.steps:
            return f'{what}, no step of this run'
        return f'{what} (step {found}) where step {step} was due'
