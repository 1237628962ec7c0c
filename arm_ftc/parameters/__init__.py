"""
Every run parameter, declared once: name, default, description, rule, and who reads it.

The same ROS 2 parameter YAML files drive the nodes (through `--ros-args --params-file`) and the
ROS-free closed loop (through `load_config`), and both read them through `GraphParameters`: the
sections of a file (`/**`, a node's name, wildcards and namespaces), `-p` rules and remaps are
merged as rcl merges them, each node reads its own section and `/**`, and `resolve` checks the
values. So a file that one accepts the other accepts too. A parameter or file that breaks a rule
raises `ConfigError`, whose one-line message names the parameter or file, what is wrong and, where
it helps, what to write instead.

The modules, each importing only those above it: `schema` (the one table), `rcl_yaml` (reading
YAML as rcl types it), `validation` (`resolve`, `Config`), `graph` (ROS arguments merged per
node, `load_config`) and `outputs` (the bag directory, the memory, the reproducing file).
"""
from arm_ftc.parameters.graph import (
    GraphParameters,
    load_config,
    load_parameter_file,
    OVERRIDDEN,
    ros_arguments,
    same_value,
    split_ros_arguments,
)
from arm_ftc.parameters.outputs import (
    check_bag_output,
    check_in_memory,
    from_parameter_file,
    to_parameter_file,
)
from arm_ftc.parameters.rcl_yaml import (
    file_sections,
    flatten,
    parse_yaml,
    read_yaml,
    scalar_value,
)
from arm_ftc.parameters.schema import (
    ConfigError,
    describe_markdown,
    MAX_FILE_BYTES,
    MAX_GAMMA_TERM,
    MAX_LOOP_BYTES,
    MAX_NESTING,
    MAX_STEPS,
    MAX_SUBSTEPS,
    NODES,
    Parameter,
    parameters_of,
    readers_of,
    ROS_OWNED_PREFIXES,
    RUN_SECTIONS,
    SCHEMA,
    SECTIONS,
    URDF_OPTIONS,
)
from arm_ftc.parameters.validation import (
    check_known,
    Config,
    find_package_file,
    make_run_model,
    make_run_physics,
    resolve,
    share_directories,
)

__all__ = [
    'check_bag_output', 'check_in_memory', 'check_known', 'Config', 'ConfigError',
    'describe_markdown', 'file_sections', 'find_package_file', 'flatten', 'from_parameter_file',
    'GraphParameters', 'load_config', 'load_parameter_file', 'make_run_model', 'make_run_physics',
    'MAX_FILE_BYTES',
    'MAX_GAMMA_TERM', 'MAX_LOOP_BYTES', 'MAX_NESTING', 'MAX_STEPS', 'MAX_SUBSTEPS', 'NODES',
    'OVERRIDDEN', 'Parameter', 'parameters_of', 'parse_yaml', 'read_yaml', 'readers_of',
    'resolve', 'ros_arguments', 'ROS_OWNED_PREFIXES', 'RUN_SECTIONS', 'same_value',
    'scalar_value', 'SCHEMA', 'SECTIONS', 'share_directories', 'split_ros_arguments',
    'to_parameter_file', 'URDF_OPTIONS',
]
