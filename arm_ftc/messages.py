"""Conversions between the graph's messages and numpy arrays, with the checks every input gets.

A message of the wrong length, with a non-finite value or with the wrong joint names raises
`MessageError`; the node logs it and keeps its last valid input (see `arm_ftc.nodes.common`).
"""
from array import array

import numpy as np
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension


class MessageError(ValueError):
    pass


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def to_stamp(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def clock_message(ns):
    return Clock(clock=to_stamp(ns))


def _doubles(values):
    # array('d') is what rclpy stores for float64 sequences; building it from bytes skips
    # rclpy's per-element type checks on every publish.
    return array("d", np.ascontiguousarray(values, dtype=float).tobytes())


class JointStateCodec:
    """Builds and checks JointState messages for one arm's joint names.

    `encode` refills one message object: publish() serialises it at once, so reuse is safe, and
    it saves building the message, its header and its name list on every step.
    """

    def __init__(self, joint_names):
        self.joint_names = list(joint_names)
        self.n = len(self.joint_names)
        self._msg = JointState()
        self._msg.name = self.joint_names

    def encode(self, ns, position, velocity, effort=None):
        msg = self._msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.position = _doubles(position)
        msg.velocity = _doubles(velocity)
        if effort is not None:
            msg.effort = _doubles(effort)
        return msg

    def decode(self, msg, topic):
        """(stamp_ns, position, velocity, effort or None), checked."""
        if list(msg.name) != self.joint_names:
            raise MessageError(f"{topic}: joint names {list(msg.name)} do not match {self.joint_names}")
        position = np.frombuffer(msg.position, dtype=float) if len(msg.position) else np.empty(0)
        velocity = np.frombuffer(msg.velocity, dtype=float) if len(msg.velocity) else np.empty(0)
        for field, values in (("position", position), ("velocity", velocity)):
            if len(values) != self.n:
                raise MessageError(f"{topic}: {field} has {len(values)} values, expected {self.n}")
            if not np.all(np.isfinite(values)):
                raise MessageError(f"{topic}: {field} holds a non-finite value {values.tolist()}")
        effort = np.frombuffer(msg.effort, dtype=float) if len(msg.effort) == self.n else None
        return stamp_ns(msg.header.stamp), position.copy(), velocity.copy(), effort


class ArrayCodec:
    """Float64MultiArray with a labelled row-major layout: rows named by `row_labels`, columns by
    `column_labels` (joint or parameter names). A single row is a one-dimensional layout."""

    def __init__(self, row_labels, column_labels):
        self.rows = list(row_labels)
        self.columns = list(column_labels)
        self.size = len(self.rows) * len(self.columns)
        cols = len(self.columns)
        dims = []
        if len(self.rows) > 1:
            dims.append(MultiArrayDimension(label=",".join(self.rows), size=len(self.rows), stride=self.size))
        dims.append(MultiArrayDimension(label=",".join(self.columns), size=cols, stride=cols))
        # One message refilled per call (see JointStateCodec): the layout is built once.
        self._msg = Float64MultiArray()
        self._msg.layout.dim = dims

    def encode(self, *rows):
        self._msg.data = _doubles(np.concatenate(rows) if len(rows) > 1 else rows[0])
        return self._msg

    def decode(self, msg, topic):
        data = np.frombuffer(msg.data, dtype=float) if len(msg.data) else np.empty(0)
        if len(data) != self.size:
            raise MessageError(f"{topic}: {len(data)} values, expected {self.size} "
                               f"({' then '.join(self.rows)} for {', '.join(self.columns)})")
        if not np.all(np.isfinite(data)):
            raise MessageError(f"{topic}: non-finite value in {data.tolist()}")
        return data.reshape(len(self.rows), len(self.columns)) if len(self.rows) > 1 else data.copy()


def codecs(model):
    """The codec of every array topic for `model`, by topic."""
    from arm_ftc import topics
    joints = model.joint_names
    return {
        topics.FILTER_INPUT: ArrayCodec(["alpha1"], joints),
        topics.FILTER_OUTPUT: ArrayCodec(["x2c", "x2c_dot"], joints),
        topics.EFFORT_COMMANDS: ArrayCodec(["tau"], joints),
        topics.PARAMETER_ESTIMATES: ArrayCodec(["theta_hat"], model.parameter_names),
        topics.CONTROLLER_STATE: ArrayCodec(["x1_tilde", "v1", "v2", "xi1"], joints),
    }
