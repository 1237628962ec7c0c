"""A recorded run as the same signals the ROS-free closed loop returns (`closed_loop.SIGNALS`)."""
from pathlib import Path

from arm_ftc import topics
from arm_ftc.bag.reader import bag_metadata, read_topic_arrays
from arm_ftc.core.closed_loop import Trajectory
from arm_ftc.nodes.recorder import CONFIG_RECORD, TOPICS_RECORD
from arm_ftc.parameters import from_parameter_file
import numpy as np
import yaml


def load_run(bag):
    """
    Load the trajectory of a bag, rows aligned by step.

    joint_states of step k carries the effort psi_{k-1} (what drove the arm to q_k), so psi is
    shifted back by one row to sit beside the tau_k it came from; the last step's psi is not in
    the bag and is NaN. Topics are read under the names they were recorded with (a namespace,
    a remap); an array's values start at its data_offset (a lockstep array's stamp precedes
    them: arm_ftc.messages).
    """
    names = recorded_names(bag)

    def table(topic):
        return read_topic_arrays(bag, names[topic.name])

    joint = table(topics.JOINT_STATES)
    desired = table(topics.DESIRED_JOINT_STATES)
    steps = min(len(joint), len(desired))
    t = joint.stamp_ns[:steps] / 1e9
    n = joint['position'].shape[1]
    signals = {'q': joint['position'], 'qd': joint['velocity'], 'xd': desired['position'],
               'xd_dot': desired['velocity']}
    psi = np.full((len(joint), n), np.nan)
    psi[:-1] = joint['effort'][1:]
    signals['psi'] = psi
    columns = ((topics.FILTER_INPUT, ('alpha1',)),
               (topics.FILTER_OUTPUT, ('x2c', 'x2c_dot')),
               (topics.EFFORT_COMMANDS, ('tau',)),
               (topics.PARAMETER_ESTIMATES, ('theta_hat',)),
               (topics.CONTROLLER_STATE, ('x1_tilde', 'v1', 'v2', 'xi1')))
    for topic, rows in columns:
        arrays = table(topic)
        data = arrays['data'][:, arrays.info.get('data_offset', 0):]
        steps = min(steps, len(data))
        width = data.shape[1] // len(rows)
        for i, name in enumerate(rows):
            signals[name] = data[:, i * width:(i + 1) * width]
    # No topic carries the torque after the plant's effort limit; it is tau clipped by the limit
    # the run was configured with (the plant's saturation is exactly that clip).
    limit = run_parameters(bag).get('plant.effort_limit') or []
    if len(limit):
        limit = np.asarray(limit)
        signals['tau_applied'] = np.clip(signals['tau'], -limit, limit)
    else:
        signals['tau_applied'] = signals['tau']
    return Trajectory(t[:steps], {name: a[:steps] for name, a in signals.items()})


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
