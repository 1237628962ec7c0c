"""A recorded run as the same signals the ROS-free closed loop returns (`closed_loop.SIGNALS`)."""
from pathlib import Path

from arm_ftc import topics
from arm_ftc.bag import bag_metadata, CONFIG_RECORD, read_payloads
from arm_ftc.core.closed_loop import Trajectory
from arm_ftc.messages import decode_arrays
import numpy as np
import yaml


def load_run(bag):
    """Trajectory of a bag, rows aligned by step.

    joint_states of step k carries the effort psi_{k-1} (what drove the arm to q_k), so psi is
    shifted back by one row to sit beside the tau_k it came from; the last step's psi is not in
    the bag and is NaN.
    """
    array_topics = (topics.FILTER_INPUT, topics.FILTER_OUTPUT, topics.EFFORT_COMMANDS,
                    topics.PARAMETER_ESTIMATES, topics.CONTROLLER_STATE)
    tables = {name: decode_arrays(name, *found) for name, found in read_payloads(bag, [
        '/' + topic.name.lstrip('/') for topic in (
            topics.JOINT_STATES, topics.DESIRED_JOINT_STATES, *array_topics)]).items()}

    def table(topic):
        return tables['/' + topic.name.lstrip('/')]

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
    for topic, names in ((topics.FILTER_INPUT, ('alpha1',)), (topics.FILTER_OUTPUT, ('x2c', 'x2c_dot')),
                         (topics.EFFORT_COMMANDS, ('tau',)), (topics.PARAMETER_ESTIMATES, ('theta_hat',)),
                         (topics.CONTROLLER_STATE, ('x1_tilde', 'v1', 'v2', 'xi1'))):
        data = table(topic)['data']
        steps = min(steps, len(data))
        width = data.shape[1] // len(names)
        for i, name in enumerate(names):
            signals[name] = data[:, i * width:(i + 1) * width]
    # No topic carries the torque after the plant's effort limit; it is tau clipped by the limit
    # the run was configured with (the plant's saturation is exactly that clip).
    limit = run_parameters(bag).get('plant.effort_limit') or []
    signals['tau_applied'] = np.clip(signals['tau'], -np.asarray(limit), np.asarray(limit)) if len(limit) \
        else signals['tau']
    return Trajectory(t[:steps], {name: a[:steps] for name, a in signals.items()})


def run_parameters(bag):
    """The resolved parameters the run was made with, as {full name: value}."""
    from arm_ftc.parameters import _flatten
    record = bag_metadata(bag).get(CONFIG_RECORD)
    if record is None:
        raise ValueError(f'{bag}: no {CONFIG_RECORD} metadata record; not an arm_ftc bag')
    document = yaml.safe_load(record['parameters_yaml'])
    return dict(_flatten(document['/**']['ros__parameters']))


def run_info(bag):
    """The wall-clock figures the runner left beside the bag (run_info.yaml), or {}."""
    from arm_ftc.nodes.recorder import RUN_INFO_FILE
    path = Path(bag)
    path = (path if path.is_dir() else path.parent) / RUN_INFO_FILE
    return yaml.safe_load(path.read_text()) if path.exists() else {}
