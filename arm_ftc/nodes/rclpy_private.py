"""
Every use of rclpy's private API in arm_ftc, so that a change in rclpy breaks this one module.

test/test_rclpy_private.py checks each of them against the installed rclpy.
"""
from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError

__all__ = ['parameter_overrides', 'parameter_values', 'raw_publisher', 'RCLError',
           'UnknownROSArgsError']

# RCLError is what rclpy.init and Node raise when rcl rejects the command line or a parameter
# file, UnknownROSArgsError what rclpy.init raises for a flag rcl does not know. rclpy re-exports
# them nowhere public, and catching Exception instead would also turn our own bugs into
# one-line "bad argument" exits.


def raw_publisher(publisher):
    """
    Return the function that publishes CDR bytes on the rclpy `publisher`.

    It is publish_raw of the pybind11 publisher behind Publisher.handle. The public
    Publisher.publish(bytes) ends in the same call, after a type dispatch and a handle guard on
    every message; the graph publishes only bytes and destroys its nodes only after the executor
    stopped calling them, so neither is needed on its step path.
    """
    return publisher.handle.publish_raw


def parameter_overrides(node):
    """
    Return the names of the parameters the command line and parameter files gave `node`.

    rclpy keeps them in Node._parameter_overrides. Its public API reads an override only through
    declare_parameter of a name the node knows (or declares them all, untyped and writable, with
    automatically_declare_parameters_from_overrides), so a misspelt name, which the node never
    declares, is otherwise ignored without a word.
    """
    return list(node._parameter_overrides)


def parameter_values(node):
    """
    Return {name: value} of what the command line and parameter files gave `node`.

    The values of Node._parameter_overrides, arrays as lists; None where rcl has no value (an
    empty list in a file). Read before the node declares anything, so that the values can be
    checked before they are declared (nodes.common.declare_and_resolve).
    """
    values = {}
    for name, parameter in node._parameter_overrides.items():
        value = parameter.value
        values[name] = value.tolist() if hasattr(value, 'tolist') else value
    return values
