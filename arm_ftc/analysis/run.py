"""A recorded run as the same signals the ROS-free closed loop returns (`closed_loop.SIGNALS`)."""
import functools
from pathlib import Path

from arm_ftc import topics
from arm_ftc.bag import bag_metadata, bag_topics, CONFIG_RECORD, read_payloads
from arm_ftc.core.closed_loop import Trajectory
from arm_ftc.messages import decode_arrays
from arm_ftc.nodes.recorder import TOPICS_RECORD
from arm_ftc.parameters import from_parameter_file
import numpy as np
import yaml


def load_run(bag):
    """
    Return the Trajectory of a bag, rows aligned by step.

    A row is a step that every topic holds (by log time, the step's time in lockstep), so a
    recovered bag with a lost chunk has a gap, not misaligned rows. joint_states of step k
    carries the effort psi_{k-1} (what drove the arm to q_k), so psi is taken from the next step
    to sit beside the tau_k it came from; where that step is not in the bag, it is NaN. A bag
    without one of the topics, or without a message on one, raises RunError. Topics
    are read under the names they were recorded with (a namespace, a remap); an array's values
    start at its data_offset (a lockstep array's stamp precedes them: arm_ftc.messages). The
    Trajectory's `joint_names` are those joint_states carries.
    """
    array_topics = ((topics.FILTER_INPUT, ('alpha1',)),
                    (topics.FILTER_OUTPUT, ('x2c', 'x2c_dot')),
                    (topics.EFFORT_COMMANDS, ('tau',)),
                    (topics.PARAMETER_ESTIMATES, ('theta_hat',)),
                    (topics.CONTROLLER_STATE, ('x1_tilde', 'v1', 'v2', 'xi1')))
    recorded = recorded_names(bag)
    names = [recorded[topic.name] for topic in (
        topics.JOINT_STATES, topics.DESIRED_JOINT_STATES, *(topic for topic, _ in array_topics))]
    try:
        payloads = read_payloads(bag, names)
    except KeyError:  # a topic the recorder records is not in the bag at all
        found = set(bag_topics(bag))
        missing = [name for name in names if name not in found]
        raise RunError(f'it has no topic {missing[0]}, which every arm_ftc run records (it '
                       f"holds {', '.join(sorted(found)[:6]) or 'no topic'})") from None
    empty = [name for name, (_, times, _) in payloads.items() if not times]
    if empty:
        raise RunError(f'no message on {empty[0]}: the bag holds no complete step')
    tables = [decode_arrays(name, *found) for name, found in payloads.items()]
    steps = tables[0].log_time_ns
    if not all(np.array_equal(table.log_time_ns, steps) for table in tables):  # a gap, say
        steps = functools.reduce(np.intersect1d, [table.log_time_ns for table in tables])

    def rows(table, later_ns=0):
        index = np.searchsorted(table.log_time_ns, steps + later_ns)
        found = index < len(table)
        found[found] = table.log_time_ns[index[found]] == (steps + later_ns)[found]
        return np.where(found, index, 0), found

    joint, desired = tables[:2]
    (at, _), (desired_at, _) = rows(joint), rows(desired)
    # joint_states of a URDF arm carries its locked and mimic joints after the controlled ones
    n = desired['position'].shape[1]
    signals = {'q': joint['position'][at, :n], 'qd': joint['velocity'][at, :n],
               'xd': desired['position'][desired_at], 'xd_dot': desired['velocity'][desired_at]}
    parameters = run_parameters(bag)
    next_at, found = rows(joint, round(parameters['control_period'] * 1e9))
    signals['psi'] = np.where(found[:, None], joint['effort'][next_at, :n], np.nan)
    for table, (_, names) in zip(tables[2:], array_topics):
        data = table['data'][rows(table)[0], table.info.get('data_offset', 0):]
        width = data.shape[1] // len(names)
        for i, name in enumerate(names):
            signals[name] = data[:, i * width:(i + 1) * width]
    # No topic carries the torque after the plant's effort limit; it is tau clipped by the limit
    # the run was configured with (the plant's saturation is exactly that clip).
    limit = np.asarray(parameters.get('plant.effort_limit') or [])
    signals['tau_applied'] = np.clip(signals['tau'], -limit, limit) if len(limit) else signals[
        'tau']
    trajectory = Trajectory(joint.stamp_ns[at] / 1e9, signals)
    trajectory.joint_names = list(joint.names)  # as joint_states names them
    return trajectory


class RunError(ValueError):
    """A bag that holds no run the report can read; str() says what it lacks."""


def recorded_names(bag):
    """Return {graph topic name: the name the bag holds it under}."""
    names = {t.name: '/' + t.name.lstrip('/') for t in topics.TOPICS}
    names.update(bag_metadata(bag).get(TOPICS_RECORD) or {})
    return names


def run_parameters(bag):
    """Return the resolved parameters the run was made with, as {full name: value}."""
    record = bag_metadata(bag).get(CONFIG_RECORD)
    if record is None:
        raise ValueError(f'{bag}: no {CONFIG_RECORD} metadata record; not an arm_ftc bag')
    return from_parameter_file(record['parameters_yaml'])


def run_info(bag):
    """Return the wall-clock figures the runner left beside the bag (run_info.yaml), or {}."""
    from arm_ftc.nodes.recorder import RUN_INFO_FILE
    path = Path(bag)
    path = (path if path.is_dir() else path.parent) / RUN_INFO_FILE
    return yaml.safe_load(path.read_text()) if path.exists() else {}
