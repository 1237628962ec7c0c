"""The defaults derived from a URDF arm (parameters/defaults.py): a run from urdf.file alone."""
import hashlib
import json
import os
from pathlib import Path

from arm_ftc.blocks import make_reference, simulate
from arm_ftc.core import stability
from arm_ftc.parameters import ConfigError, defaults, GraphParameters, load_config, NODES
from arm_ftc.parameters import resolve
from arms import write_arm
import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
# sha256 (first 16 hex digits) of the first 0.5 s of every shipped configuration's trajectory,
# computed at c8ab612, before the defaults existed: their explicit parameters must override
# every default (test_shipped_configurations_run_as_before).
FIXTURE = HERE / 'fixtures' / 'shipped_runs_c8ab612.json'


def urdf_given(path, **more):
    return {'model': 'urdf', 'urdf.file': str(path), **more}


def steady_error(trajectory, after):
    """Return the largest |x1~| per joint over t >= after."""
    return np.abs(trajectory['x1_tilde'][trajectory.t >= after]).max(axis=0)


# Arms of 2 to 7 joints: with and without a prismatic joint, light distal links in all. Seeds
# 11, 21 and 40 (2 joints, one prismatic; 3 revolute; 7, one prismatic) span that by default;
# 0, 3 and 16 (7, 6 and 5 joints, one prismatic each) are `slow`.
SLOW_ARMS = (0, 3, 16)
ARMS = [pytest.param(seed, options, id=f'seed{seed}',
                     marks=[pytest.mark.slow] if seed in SLOW_ARMS else [])
        for seed, options in [(0, {}), (3, {}), (11, {}), (16, {}), (21, {}),
                              (40, {'joints': 7, 'prismatic': 3})]]


@pytest.mark.parametrize('seed, options', ARMS)
def test_a_random_arm_tracks_with_the_defaults_alone(seed, options, tmp_path):
    """No divergence, |x1~| < 0.01 (rad or m) after 1.5 s, the URDF's limits respected."""
    path, info = write_arm(tmp_path, seed, **options)
    config = resolve(urdf_given(path, duration=3.0))
    assert not [w for w in config.warnings if 'Remark 3' not in w], config.warnings
    trajectory = simulate(config)
    assert not trajectory.stop_reason
    assert len(trajectory.t) == config.steps
    assert steady_error(trajectory, 1.5).max() < 0.01
    limits = defaults.joint_limits(config.model)
    assert np.all(np.abs(trajectory['tau_applied']) <= limits.effort)
    assert np.all(trajectory['q'] >= limits.lower) and np.all(trajectory['q'] <= limits.upper)
    assert list(limits.types) == info['types']


@pytest.mark.slow
def test_twenty_four_random_arms_track_over_six_seconds(tmp_path):
    worst = []
    for seed in range(24):
        path, _ = write_arm(tmp_path, seed)
        trajectory = simulate(resolve(urdf_given(path, duration=6.0)))
        assert not trajectory.stop_reason, seed
        worst.append(steady_error(trajectory, 3.0).max())
    assert max(worst) < 0.01, worst


def test_the_derived_values_follow_from_the_urdf(tmp_path):
    path, _ = write_arm(tmp_path, 3)
    config = resolve(urdf_given(path))
    limits = defaults.joint_limits(config.model)
    np.testing.assert_allclose(config['reference.offset'], (limits.lower + limits.upper) / 2)
    np.testing.assert_allclose(config['reference.amplitude'],
                               (limits.upper - limits.lower) / 8)  # a quarter of half the range
    peak = config['reference.amplitude'] * config['reference.frequency']
    assert np.all(peak <= 0.5 * limits.velocity + 1e-12)
    xd0, xd0_dot = make_reference(config).evaluate(0.0)  # a cosine: at rest at the top
    np.testing.assert_array_equal(config['plant.initial_position'], xd0)
    np.testing.assert_array_equal(config['plant.initial_velocity'], xd0_dot)
    np.testing.assert_allclose(xd0, config['reference.offset'] + config['reference.amplitude'])
    np.testing.assert_allclose(xd0_dot, 0.0, atol=1e-12)
    np.testing.assert_array_equal(config['plant.effort_limit'], limits.effort)
    np.testing.assert_array_equal(config['controller.effort_limit'], limits.effort)
    np.testing.assert_array_equal(config['plant.position_limit_lower'], limits.lower)
    np.testing.assert_array_equal(config['controller.initial_estimate'], config.model.theta)
    np.testing.assert_array_equal(config['controller.adaptation_gain'],
                                  0.1 * np.eye(config.model.p))
    np.testing.assert_array_equal(config.model.model.armature, np.full(config.model.n, 0.1))
    assert set(config.derived) >= {'controller.k2', 'reference.offset', 'plant.initial_position'}
    assert all(config.derived[name] for name in config.derived)


def test_the_default_gains_meet_the_rule_with_its_margin(tmp_path):
    """The largest eigenvalue of h M^-1 diag(k2 + phi2) over the samples is 2 / 4."""
    for seed in (0, 5, 40):
        path, _ = write_arm(tmp_path, seed)
        config = resolve(urdf_given(path))
        matrices = defaults.mass_matrices(
            config.model, *defaults.reference_box(config, config.model.n))
        gain = config['controller.k2'] + config['controller.phi2']
        radius, _ = stability.velocity_loop_radius(gain, matrices, config['control_period'])
        assert radius == pytest.approx(0.5, rel=2e-3)  # the gains are rounded to 4 digits
        position = config['controller.k1'] + config['controller.phi1']
        assert np.all(config['control_period'] * position < 0.1)
        # h k2 / M_jj: the diagonal rule holds with a margin too
        smallest, _ = defaults.inertia_range(matrices)
        assert np.all(config['control_period'] * gain / smallest <= 0.5 + 1e-3)


def test_every_node_derives_what_the_loop_derives(tmp_path):
    """A node given only urdf.file (a -p rule, no file) gets the values of the whole graph."""
    path, _ = write_arm(tmp_path, 16)
    graph = GraphParameters(['-p', f'urdf.file:={path}'])
    whole = graph.config()
    for node in NODES:
        config = graph.config(node)
        for name, value in config.items():
            np.testing.assert_array_equal(value, whole[name], err_msg=f'{node}: {name}')
    assert whole['model'] == 'urdf' and whole.derived
    again = GraphParameters(['-p', f'urdf.file:={path}']).config()
    for name, value in whole.items():
        np.testing.assert_array_equal(value, again[name], err_msg=name)


def test_an_explicit_parameter_overrides_its_default_and_carries_through(tmp_path):
    path, _ = write_arm(tmp_path, 3)
    base = resolve(urdf_given(path))
    n = base.model.n
    amplitude = (base['reference.amplitude'] / 2).tolist()
    config = resolve(urdf_given(path, **{'reference.amplitude': amplitude,
                                         'controller.k2': 7.0, 'urdf.limits': False}))
    assert config['controller.k2'] == 7.0
    np.testing.assert_array_equal(config['reference.amplitude'], amplitude)
    np.testing.assert_allclose(config['plant.initial_position'],
                               config['reference.offset'] + amplitude)  # q(0) = xd(0)
    assert len(config['plant.effort_limit']) == 0 and len(config['controller.effort_limit']) == 0
    assert len(config['plant.position_limit_upper']) == 0
    assert 'controller.k2' not in config.derived and 'controller.k1' in config.derived
    assert len(config['controller.k1']) == n


def test_a_reference_outside_a_joints_range_is_one_line(tmp_path):
    path, _ = write_arm(tmp_path, 3)
    base = resolve(urdf_given(path))
    offset = base['reference.offset'].tolist()
    offset[1] = float(base['plant.position_limit_upper'][1])
    with pytest.raises(ConfigError) as error:
        resolve(urdf_given(path, **{'reference.offset': offset}))
    message = str(error.value)
    assert "reference of joint 'joint2' spans" in message and 'URDF range' in message
    assert '\n' not in message
    config = resolve(urdf_given(path, **{'reference.offset': offset, 'urdf.limits': False}))
    assert config['reference.offset'][1] == offset[1]


def test_gains_take_one_number_or_one_per_joint(tmp_path):
    path, _ = write_arm(tmp_path, 11)
    n = resolve(urdf_given(path)).model.n
    config = resolve(urdf_given(path, **{'controller.k1': [3.0] * n, 'controller.phi1': 1.0,
                                         'controller.adaptation_gain': 0.2,
                                         'controller.initial_estimate': 0.5}))
    np.testing.assert_array_equal(config['controller.k1'], [3.0] * n)
    assert config['controller.phi1'] == 1.0
    np.testing.assert_array_equal(config['controller.adaptation_gain'],
                                  0.2 * np.eye(config.model.p))
    np.testing.assert_array_equal(config['controller.initial_estimate'], 0.5 * config.model.theta)
    with pytest.raises(ConfigError, match=r"'controller.k2'.*one number, or have one entry per "
                                          r'joint'):
        resolve(urdf_given(path, **{'controller.k2': [1.0] * (n + 1)}))
    with pytest.raises(ConfigError, match=r"'controller.adaptation_gain'.*> 0"):
        resolve(urdf_given(path, **{'controller.adaptation_gain': -1.0}))


def test_per_joint_gains_equal_to_one_gain_give_the_same_run_bit_for_bit():
    path = HERE.parent / 'config' / 'example1_proposed.yaml'
    scalar = load_config(path, {'duration': 0.3})
    lists = load_config(path, {'duration': 0.3, **{f'controller.{g}': [10.0, 10.0] for g in
                                                   ('k1', 'k2', 'phi1', 'phi2', 'kappa1')}})
    a, b = simulate(scalar), simulate(lists)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_gains_that_break_the_rule_are_one_warning_per_joint():
    path = HERE.parent / 'config' / 'example1_proposed.yaml'
    config = load_config(path, {'controller.k2': [10.0, 4000.0]})
    broken = [w for w in config.warnings if 'diverges' in w]
    assert len(broken) == 1 and broken[0].startswith('joint joint2:')
    assert 'controller.k2 + controller.phi2 below' in broken[0]
    config = load_config(path, {'controller.k1': 3000.0})
    broken = [w for w in config.warnings if 'position loop' in w]
    assert [w.split(':')[0] for w in broken] == ['joint joint1', 'joint joint2']
    assert not [w for w in load_config(path).warnings if 'diverges' in w]


LIGHT = """<robot name="light"><link name="base"/>
  <joint name="heavy" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="100" velocity="3"/></joint>
  <link name="a"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
    <inertia ixx="0.01" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="feather" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <origin xyz="0.4 0 0"/><limit lower="-1" upper="1" effort="1" velocity="3"/></joint>
  <link name="b"><inertial><origin xyz="0.01 0 0"/><mass value="0.001"/>
    <inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""


def test_a_joint_too_light_for_the_default_gains_is_named(tmp_path):
    path = tmp_path / 'light.urdf'
    path.write_text(LIGHT)
    config = resolve(urdf_given(path, **{'urdf.armature': 0.0, 'control_period': 0.01}))
    light = [w for w in config.warnings if 'too light' in w]
    assert len(light) == 1 and light[0].startswith('joint feather:')
    assert 'urdf.armature' in light[0]
    assert not [w for w in resolve(urdf_given(path)).warnings if 'too light' in w]


def _trajectory_digest(trajectory):
    digest = hashlib.sha256()
    for key in sorted(trajectory.signals):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(trajectory.signals[key]).tobytes())
    return digest.hexdigest()[:16]


SHIPPED = sorted(json.loads(FIXTURE.read_text()))


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_configurations_run_as_before(name):
    """The paper's eight and the URDF configurations: their 0.5 s runs as at c8ab612, bitwise."""
    if os.environ.get('ARM_FTC_NO_FIXTURE'):
        pytest.skip('ARM_FTC_NO_FIXTURE set')
    config = load_config(HERE.parent / 'config' / f'{name}.yaml', {'duration': 0.5})
    assert not config.derived
    assert _trajectory_digest(simulate(config)) == json.loads(FIXTURE.read_text())[name]


def test_the_graph_with_defaults_equals_the_loop_to_the_bit(tmp_path):
    """A random arm (a prismatic joint, a light tip) from urdf.file alone: graph == loop."""
    from arm_ftc.analysis.run import load_run, run_parameters
    from arm_ftc.core.closed_loop import SIGNALS
    from arm_ftc.runner import run_graph
    path, info = write_arm(tmp_path, 16)
    assert 'prismatic' in info['types']
    given = urdf_given(path, duration=0.1)
    result = run_graph(None, given, output=tmp_path / 'bag')
    assert not result.fault and result.steps == 100
    recorded = load_run(tmp_path / 'bag')
    oracle = simulate(resolve(given))
    again = simulate(resolve(run_parameters(tmp_path / 'bag')))  # the bag's own record
    for signal, _ in SIGNALS:
        graph, loop = recorded[signal], oracle[signal]
        if signal == 'psi':  # the bag holds psi_k in the next step's joint_states
            graph, loop = graph[:-1], loop[:-1]
        np.testing.assert_array_equal(graph, loop, err_msg=signal)
        np.testing.assert_array_equal(again[signal], oracle[signal], err_msg=signal)


def test_the_written_configuration_is_the_run_of_the_urdf(tmp_path, capsys):
    """`arm-ftc config --urdf` writes a file whose run is the --urdf run, bit for bit."""
    from arm_ftc.cli import main
    path, _ = write_arm(tmp_path, 3)
    output = tmp_path / 'my_arm.yaml'
    assert main(['config', '--urdf', str(path), '--output', str(output)]) == 0
    printed = capsys.readouterr().out
    config = resolve(urdf_given(path, duration=0.2))
    assert f'{config.model.p} base parameters' in printed
    assert all(name in printed for name in config.model.parameter_names)
    text = output.read_text()
    assert '# xd(0): the arm starts on the reference' in text
    notes = [line for line in text.splitlines() if line.startswith('    ') and
             line.lstrip().startswith('# ')]
    assert len(notes) == len(config.derived) + 1  # and the armature's
    written = load_config(output, {'duration': 0.2})
    assert not written.derived
    for name, value in config.items():
        np.testing.assert_array_equal(written[name], value, err_msg=name)
    a, b = simulate(config), simulate(written)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_loop_and_config_want_a_file_or_a_urdf(capsys):
    from arm_ftc.cli import main
    assert main(['loop']) == 2
    assert 'give --params-file FILE or --urdf FILE' in capsys.readouterr().err
    assert main(['config', '--urdf', 'no/such.urdf']) == 2
    assert "'urdf.file'" in capsys.readouterr().err


def test_five_node_processes_given_only_the_urdf_agree_with_the_one_process_run(tmp_path):
    """`ros2 run arm_ftc <node> --ros-args -p urdf.file:=FILE` for each node: the same bag."""
    import sys

    from arm_ftc.runner import run_graph
    from conftest import NodeProcesses, ros_domain_id, subprocess_env
    path, _ = write_arm(tmp_path, 21)
    bag = tmp_path / 'processes' / 'bag'
    bag.parent.mkdir()
    # peer_timeout: processes started at once on a loaded machine can be seconds apart, and a
    # node's first step loads its compiled kernels; the one-process run gets it too (same bag).
    rules = ['-p', f'urdf.file:={path}', '-p', 'duration:=0.03', '-p', 'wait_for_recorder:=true',
             '-p', 'peer_timeout:=30.0']
    commands = {name: [sys.executable, '-c', f'import sys; from arm_ftc.entry import {name}; '
                       f'sys.exit({name}())', '--ros-args', *rules]
                for name in ('recorder', 'reference', 'command_filter', 'controller', 'plant')}
    commands['recorder'] += ['-p', f'recorder.output:={bag}']
    env = subprocess_env(ROS_DOMAIN_ID=str(ros_domain_id(6)),
                         ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    with NodeProcesses(commands, env, bag.parent) as processes:
        statuses = processes.wait(timeout=120.0, what='a 30-step run of a random arm')
    assert set(statuses.values()) == {0}, processes.report()
    one = tmp_path / 'one' / 'bag'
    run_graph(None, {'urdf.file': str(path), 'duration': 0.03, 'peer_timeout': 30.0},
              output=one)
    # Not the bags' bytes: over DDS the robot_description string's CDR is padded to 4 bytes
    # (rmw), in one process it is not, which shows when the URDF's length is not a multiple of 4.
    from arm_ftc.analysis.run import load_run, run_parameters
    assert run_parameters(bag) == run_parameters(one)
    recorded, single = load_run(bag), load_run(one)
    assert len(recorded.t) == 30
    for signal in single.signals:
        np.testing.assert_array_equal(recorded[signal], single[signal], err_msg=signal)


def test_sim_and_loop_run_a_urdf_alone(tmp_path, capfd, monkeypatch):
    from arm_ftc.cli import main
    path, _ = write_arm(tmp_path, 11)
    monkeypatch.chdir(tmp_path)
    assert main(['loop', '--urdf', path.name, '--duration', '0.2']) == 0
    assert 'steps 200' in capfd.readouterr().out
    assert main(['sim', '--urdf', path.name, '--duration', '0.05']) == 0
    out = capfd.readouterr().out
    assert 'finished' in out and f"bag: {Path('output') / path.stem}" in out
    assert (tmp_path / 'output' / path.stem / 'metadata.yaml').is_file()
