"""The parameter schema, the YAML loader and validation: the paper's configs, and bad ones."""
from fractions import Fraction
from pathlib import Path

from arm_ftc.core.models import Puma560ShoulderElbow, TwoLinkArm
from arm_ftc.parameters import (
    ConfigError,
    describe_markdown,
    from_parameter_file,
    load_config,
    load_parameter_file,
    parameters_of,
    resolve,
    RUN_SECTIONS,
    SCHEMA,
    to_parameter_file,
)
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'

# name: (model class, k1 = k2, phi1 = phi2 = kappa1, r1 = r2), from the paper (equations.md).
PAPER = {
    'example1_proposed': (TwoLinkArm, 10.0, 10.0, 30.0),
    'example1_baseline_case1': (TwoLinkArm, 10.0, 0.0, 30.0),
    'example1_baseline_case2': (TwoLinkArm, 15.0, 0.0, 30.0),
    'example1_baseline_case3': (TwoLinkArm, 20.0, 0.0, 30.0),
    'example2_proposed': (Puma560ShoulderElbow, 50.0, 50.0, 80.0),
    'example2_baseline_case1': (Puma560ShoulderElbow, 50.0, 0.0, 80.0),
    'example2_baseline_case2': (Puma560ShoulderElbow, 80.0, 0.0, 80.0),
    'example2_baseline_case3': (Puma560ShoulderElbow, 100.0, 0.0, 80.0),
}


def given(name='example1_proposed', **overrides):
    values = load_parameter_file(CONFIG / f'{name}.yaml')
    for key, value in overrides.items():
        values[key.replace('__', '.')] = value
    return values


# -- the paper's configurations ----------------------------------------------------------------

def test_load_config_checks_the_file_with_its_overrides():
    path = CONFIG / 'example1_proposed.yaml'
    overrides = {'duration': 0.5, 'plant.initial_position': [0.1, 0.2]}
    cfg = load_config(path, overrides)
    assert cfg['duration'] == 0.5 and cfg.steps == 500
    np.testing.assert_array_equal(cfg['plant.initial_position'], [0.1, 0.2])
    by_hand = resolve(dict(load_parameter_file(path), **overrides))
    assert set(cfg) == set(by_hand)
    for name in cfg:
        np.testing.assert_array_equal(cfg[name], by_hand[name], err_msg=name)
    with pytest.raises(ConfigError, match="unknown parameter 'durration'"):
        load_config(path, {'durration': 0.5})
    with pytest.raises(ConfigError, match="'duration' = -1.0: must be > 0"):
        load_config(path, {'duration': -1.0})
    assert set(load_config(path, sections=('plant',))) == {p.name for p in parameters_of('plant')}


def test_from_parameter_file_reads_what_to_parameter_file_writes():
    cfg = load_config(CONFIG / 'example2_proposed.yaml')
    values = from_parameter_file(to_parameter_file(cfg))
    assert set(values) == {n for n in cfg if SCHEMA[n].section in RUN_SECTIONS}
    again = resolve(values)
    for name in values:
        np.testing.assert_array_equal(again[name], cfg[name], err_msg=name)


# Beyond the paper (test/test_urdf_parameters.py): its examples from their URDFs, six joints.
URDF_CONFIGS = [name.replace('_', '_urdf_', 1) for name in PAPER] + [
    f'puma560_six_{run}' for run in ('proposed', 'baseline_case1', 'baseline_case2',
                                     'baseline_case3')]


# Example 1 on the MuJoCo plant (test/test_mujoco_engine.py).
MUJOCO_CONFIGS = [name.replace('_', '_mujoco_', 1) for name in PAPER
                  if name.startswith('example1')]


def test_every_config_is_listed():
    assert sorted(p.stem for p in CONFIG.glob('*.yaml')) == sorted(
        [*PAPER, *URDF_CONFIGS, *MUJOCO_CONFIGS])


@pytest.mark.parametrize('name', sorted(PAPER))
def test_paper_config_loads_and_resolves(name):
    model_class, k, phi, r = PAPER[name]
    cfg = load_config(CONFIG / f'{name}.yaml')
    assert type(cfg.model) is model_class
    p = cfg.model.p
    assert cfg.gamma == Fraction(3, 5)
    assert cfg['control_period'] == 0.001 and cfg.period_ns == 1_000_000
    assert cfg['duration'] == 20.0 and cfg.steps == 20000
    assert cfg['controller.k1'] == cfg['controller.k2'] == k
    assert cfg['controller.phi1'] == cfg['controller.phi2'] == cfg['controller.kappa1'] == phi
    np.testing.assert_array_equal(cfg['command_filter.r1'], [r, r])
    np.testing.assert_array_equal(cfg['command_filter.r2'], [r, r])
    np.testing.assert_array_equal(cfg['controller.adaptation_gain'], 0.1 * np.eye(p))
    assert cfg['controller.rho'] == 1.0
    assert cfg['controller.initial_estimate'].shape == (p,)
    np.testing.assert_array_equal(cfg['plant.backlash.slope'], [1.0, 1.0])
    np.testing.assert_array_equal(cfg['plant.backlash.right'], [1.0, 1.0])
    np.testing.assert_array_equal(cfg['plant.backlash.left'], [-1.0, -1.0])
    np.testing.assert_array_equal(cfg['reference.amplitude'], [2.0, 2.0])
    np.testing.assert_allclose(cfg['reference.phase'], [0.0, np.pi / 2], rtol=0, atol=1e-15)
    if model_class is TwoLinkArm:
        np.testing.assert_allclose(cfg['plant.initial_position'], [0.43 * np.pi, -0.52 * np.pi],
                                   atol=1e-14)
        np.testing.assert_array_equal(cfg['controller.initial_estimate'], [1.6, 1.2, 2.0])
    else:
        # The project's choice for Example 2: theta^(0) = theta / 2.
        np.testing.assert_allclose(cfg['controller.initial_estimate'], cfg.model.theta / 2,
                                   rtol=1e-9)


@pytest.mark.parametrize('name', sorted(PAPER))
def test_remark3_warnings(name):
    """The baselines (phi1 = kappa1 = 0) break Remark 3's conditions; the proposed ones don't."""
    warnings = resolve(load_parameter_file(CONFIG / f'{name}.yaml')).warnings
    if 'baseline' in name:
        assert any('kappa1' in w for w in warnings), warnings
        assert any('phi1' in w for w in warnings), warnings
        assert all('Remark 3' in w for w in warnings)
    else:
        assert warnings == []


@pytest.mark.parametrize('overrides, term', [
    ({'controller__k1': 1.0}, 'k1'),
    ({'controller__k2': 0.5}, 'k2'),
    ({'controller__kappa1': 0.5, 'controller__phi1': 10.0}, 'kappa1'),
    ({'controller__phi1': 6.25}, 'phi1'),          # kappa1 / (1 + 3/5) = 6.25, not strictly above
])
def test_remark3_each_condition_warns(overrides, term):
    warnings = resolve(given(**overrides)).warnings
    assert len(warnings) == 1 and f'{term} = ' in warnings[0], warnings


def test_remark3_just_above_the_bound_is_silent():
    assert resolve(given(controller__phi1=6.26, controller__k1=1.01, controller__k2=0.51,
                         controller__kappa1=10.0)).warnings == []


def test_full_gain_matrix_for_puma560():
    L = np.tril(np.ones((7, 7))) * 0.1 + np.eye(7)
    gain = L @ L.T
    cfg = resolve(given('example2_proposed', controller__adaptation_gain=gain.ravel().tolist()))
    np.testing.assert_allclose(cfg['controller.adaptation_gain'], gain)


# -- bad values --------------------------------------------------------------------------------

def assert_config_error(values, name, value_text):
    with pytest.raises(ConfigError) as info:
        resolve(values)
    message = str(info.value)
    assert name in message, message
    assert f'= {value_text}' in message, message   # "parameter 'name' = value: rule"
    assert '\n' not in message


BAD_VALUES = [
    # gamma = g1/g2 must be a ratio of positive odd integers in (1/2, 1)
    ('example1_proposed', {'controller__gamma_numerator': 4}, 'controller.gamma_numerator', '4'),
    ('example1_proposed', {'controller__gamma_denominator': 4},
     'controller.gamma_denominator', '4'),
    ('example1_proposed', {'controller__gamma_numerator': 5, 'controller__gamma_denominator': 3},
     'controller.gamma_numerator', '5/3'),
    ('example1_proposed', {'controller__gamma_numerator': 1, 'controller__gamma_denominator': 3},
     'controller.gamma_denominator', '1/3'),
    ('example1_proposed', {'controller__gamma_numerator': 3, 'controller__gamma_denominator': 3},
     'controller.gamma_numerator', '3/3'),
    ('example1_proposed', {'controller__gamma_numerator': -3}, 'controller.gamma_numerator', '-3'),
    ('example1_proposed', {'controller__gamma_numerator': 0.6},
     'controller.gamma_numerator', '0.6'),
    # negative gains
    ('example1_proposed', {'controller__k1': -1.0}, 'controller.k1', '-1.0'),
    ('example1_proposed', {'controller__k2': -2.5}, 'controller.k2', '-2.5'),
    ('example1_proposed', {'controller__phi1': -10.0}, 'controller.phi1', '-10.0'),
    ('example1_proposed', {'controller__phi2': -0.1}, 'controller.phi2', '-0.1'),
    ('example1_proposed', {'controller__kappa1': -3.0}, 'controller.kappa1', '-3.0'),
    ('example1_proposed', {'controller__rho': -1.0}, 'controller.rho', '-1.0'),
    ('example1_proposed', {'command_filter__r1': [30.0, -30.0]}, 'command_filter.r1',
     '[30.0, -30.0]'),
    ('example1_proposed', {'command_filter__r2': [0.0, 30.0]}, 'command_filter.r2', '[0.0, 30.0]'),
    # Gamma
    ('example1_proposed',
     {'controller__adaptation_gain': [0.1, 0.2, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1]},
     'controller.adaptation_gain', '[0.1, 0.2, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1]'),
    ('example1_proposed', {'controller__adaptation_gain': [0.1, -0.1, 0.1]},
     'controller.adaptation_gain', '[0.1, -0.1, 0.1]'),
    ('example1_proposed', {'controller__adaptation_gain': [0.1, 0.0, 0.1]},
     'controller.adaptation_gain', '[0.1, 0.0, 0.1]'),
    ('example1_proposed',  # symmetric, indefinite
     {'controller__adaptation_gain': [1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]},
     'controller.adaptation_gain', '[1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]'),
    ('example1_proposed', {'controller__adaptation_gain': [0.1, 0.1, 0.1, 0.1]},
     'controller.adaptation_gain', '[0.1, 0.1, 0.1, 0.1]'),
    ('example1_proposed', {'controller__adaptation_gain': [0.1] * 7},
     'controller.adaptation_gain', str([0.1] * 7)),
    ('example2_proposed', {'controller__adaptation_gain': [0.1, 0.1, 0.1]},
     'controller.adaptation_gain', '[0.1, 0.1, 0.1]'),
    ('example2_proposed', {'controller__adaptation_gain': [0.1] * 9},
     'controller.adaptation_gain', str([0.1] * 9)),
    # vectors of the wrong length
    ('example1_proposed', {'plant__initial_position': [0.1]}, 'plant.initial_position', '[0.1]'),
    ('example1_proposed', {'plant__initial_velocity': [0.0, 0.0, 0.0]}, 'plant.initial_velocity',
     '[0.0, 0.0, 0.0]'),
    ('example1_proposed', {'reference__amplitude': [2.0]}, 'reference.amplitude', '[2.0]'),
    ('example1_proposed', {'command_filter__r1': [30.0, 30.0, 30.0]}, 'command_filter.r1',
     '[30.0, 30.0, 30.0]'),
    ('example1_proposed', {'controller__initial_estimate': [1.6, 1.2]},
     'controller.initial_estimate', '[1.6, 1.2]'),
    ('example2_proposed', {'controller__initial_estimate': [1.6, 1.2, 2.0]},
     'controller.initial_estimate', '[1.6, 1.2, 2.0]'),
    # backlash
    ('example1_proposed', {'plant__backlash__slope': [
     0.0, 1.0]}, 'plant.backlash.slope', '[0.0, 1.0]'),
    ('example1_proposed', {'plant__backlash__slope': [
     1.0, -1.0]}, 'plant.backlash.slope', '[1.0, -1.0]'),
    ('example1_proposed', {'plant__backlash__right': [
     1.0, 0.0]}, 'plant.backlash.right', '[1.0, 0.0]'),
    ('example1_proposed', {
     'plant__backlash__right': [-1.0, 1.0]}, 'plant.backlash.right', '[-1.0, 1.0]'),
    ('example1_proposed', {'plant__backlash__left': [
     0.0, -1.0]}, 'plant.backlash.left', '[0.0, -1.0]'),
    ('example1_proposed', {
     'plant__backlash__left': [-1.0, 0.5]}, 'plant.backlash.left', '[-1.0, 0.5]'),
    # periods and substeps
    ('example1_proposed', {'control_period': 0.0}, 'control_period', '0.0'),
    ('example1_proposed', {'control_period': -0.001}, 'control_period', '-0.001'),
    ('example1_proposed', {'plant__substeps': 0}, 'plant.substeps', '0'),
    ('example1_proposed', {'plant__substeps': -2}, 'plant.substeps', '-2'),
    ('example1_proposed', {'plant__substeps': 2.5}, 'plant.substeps', '2.5'),
    ('example1_proposed', {'command_filter__substeps': 0}, 'command_filter.substeps', '0'),
    ('example1_proposed', {'controller__substeps': 0}, 'controller.substeps', '0'),
    # unknown choices
    ('example1_proposed', {'model': 'three_link'}, 'model', "'three_link'"),
    ('example1_proposed', {'reference__type': 'ramp'}, 'reference.type', "'ramp'"),
    ('example1_proposed', {'command_filter__discretisation': 'rk4'},
     'command_filter.discretisation', "'rk4'"),
    ('example1_proposed', {'controller__leakage': 'Gamma'}, 'controller.leakage', "'Gamma'"),
    ('example1_proposed', {'command_filter__x2c_dot_sample': 'midpoint'},
     'command_filter.x2c_dot_sample', "'midpoint'"),
    # not numbers / not finite (as dictionaries; the YAML spelling is tested below)
    ('example1_proposed', {'controller__k1': 'ten'}, 'controller.k1', "'ten'"),
    ('example1_proposed', {'controller__k1': True}, 'controller.k1', 'True'),
    ('example1_proposed', {'controller__rho': float('nan')}, 'controller.rho', 'nan'),
    ('example1_proposed', {'plant__initial_position': [float('inf'), 0.0]},
     'plant.initial_position', '[inf, 0.0]'),
]


@pytest.mark.parametrize('name, overrides, parameter, value_text', BAD_VALUES,
                         ids=[f'{b[2]}={b[3]}' for b in BAD_VALUES])
def test_bad_value_raises_config_error_naming_parameter_and_value(name, overrides, parameter,
                                                                  value_text):
    assert_config_error(given(name, **overrides), parameter, value_text)


def test_required_parameter_missing():
    values = given()
    del values['controller.k1']
    assert_config_error(values, 'controller.k1', 'None')


# -- the YAML files themselves -----------------------------------------------------------------

def yaml_variant(tmp_path, replacements, name='example1_proposed'):
    """Write the config file to tmp_path with exact-text line replacements; return its path."""
    text = (CONFIG / f'{name}.yaml').read_text()
    for old, new in replacements.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / 'variant.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('old, new, parameter, value_text', [
    ('control_period: 0.001', 'control_period: .inf', 'control_period', 'inf'),
    ('rho: 1.0', 'rho: .nan', 'controller.rho', 'nan'),
    ('k1: 10.0', 'k1: -.inf', 'controller.k1', '-inf'),
    ('initial_position: [1.350884841043611, -1.6336281798666925]', 'initial_position: [.nan, 0.0]',
     'plant.initial_position', '[nan, 0.0]'),
    ('adaptation_gain: [0.1, 0.1, 0.1]', 'adaptation_gain: [.inf, 0.1, 0.1]',
     'controller.adaptation_gain', '[inf, 0.1, 0.1]'),
    ('r1: [30.0, 30.0]', 'r1: [30.0, .Inf]', 'command_filter.r1', '[30.0, inf]'),
])
def test_non_finite_yaml_numbers(tmp_path, old, new, parameter, value_text):
    values = load_parameter_file(yaml_variant(tmp_path, {old: new}))
    assert_config_error(values, parameter, value_text)


def test_missing_file(tmp_path):
    path = tmp_path / 'nowhere.yaml'
    with pytest.raises(ConfigError, match='nowhere.yaml'):
        load_parameter_file(path)


def test_not_yaml(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('/**:\n  ros__parameters:\n    model: [two_link\n    k1: {\n')
    with pytest.raises(ConfigError, match='broken.yaml') as info:
        load_parameter_file(path)
    assert 'YAML' in str(info.value)


@pytest.mark.parametrize('text', ['just a string\n', '- 1\n- 2\n', '/**:\n  parameters: {}\n'])
def test_not_a_parameter_file(tmp_path, text):
    path = tmp_path / 'odd.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match='odd.yaml'):
        load_parameter_file(path)


def test_unknown_parameter(tmp_path):
    path = yaml_variant(tmp_path, {'      k1: 10.0': '      kk1: 10.0'})
    with pytest.raises(ConfigError) as info:
        load_parameter_file(path)
    message = str(info.value)
    assert 'controller.kk1' in message and 'controller.k1' in message, message  # with a suggestion


def test_ros_owned_parameters_are_accepted_and_left_to_ros():
    """Parameters rclpy declares itself pass the check and are not part of the configuration."""
    plain = resolve(given())
    with_ros = resolve(given(use_sim_time=True, **{
        'qos_overrides./clock.subscription.depth': 10, 'start_type_description_service': False}))
    assert set(with_ros) == set(plain) == set(SCHEMA)
    for name in plain:
        np.testing.assert_array_equal(with_ros[name], plain[name], err_msg=name)


def test_mixed_int_float_list(tmp_path):
    path = yaml_variant(tmp_path, {'slope: [1.0, 1.0]': 'slope: [1, 1.0]'})
    with pytest.raises(ConfigError) as info:
        load_parameter_file(path)
    message = str(info.value)
    assert 'plant.backlash.slope' in message and '[1, 1.0]' in message, message


def test_a_node_section_after_the_shared_one_wins_for_its_node(tmp_path):
    """As rcl merges them: the controller reads k1 = 12.0 from its own section."""
    text = (CONFIG / 'example1_proposed.yaml').read_text()
    text += 'controller:\n  ros__parameters:\n    controller:\n      k1: 12.0\n'
    path = tmp_path / 'sections.yaml'
    path.write_text(text)
    assert load_config(path)['controller.k1'] == 12.0


def test_nodes_that_would_disagree_on_a_shared_parameter(tmp_path):
    text = (CONFIG / 'example1_proposed.yaml').read_text()
    text += 'plant:\n  ros__parameters:\n    duration: 5.0\n'
    path = tmp_path / 'conflict.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_parameter_file(path)
    assert str(info.value) == (
        f"parameter 'duration' is 5.0 for node 'plant' (section 'plant' of {str(path)!r}) but "
        f"20.0 for node 'reference' (section '/**' of {str(path)!r}): the nodes must agree on it")


# -- the generated reference -------------------------------------------------------------------

PAPER_PARAMETERS = [
    'model', 'control_period', 'duration',
    'plant.substeps', 'plant.initial_position', 'plant.initial_velocity', 'plant.backlash.slope',
    'plant.backlash.right', 'plant.backlash.left', 'plant.backlash.initial_output',
    'reference.type', 'reference.amplitude', 'reference.frequency', 'reference.phase',
    'reference.offset',
    'command_filter.r1', 'command_filter.r2', 'command_filter.discretisation',
    'command_filter.substeps',
    'command_filter.x2c_dot_sample',
    'controller.k1', 'controller.k2', 'controller.phi1', 'controller.phi2', 'controller.kappa1',
    'controller.gamma_numerator', 'controller.gamma_denominator', 'controller.adaptation_gain',
    'controller.rho', 'controller.leakage', 'controller.initial_estimate', 'controller.substeps',
]


def test_describe_markdown_lists_every_parameter():
    table = describe_markdown()
    rows = [line for line in table.splitlines() if line.startswith('| `')]
    names = [row.split('`')[1] for row in rows]
    assert sorted(names) == sorted(SCHEMA)                  # every parameter, once
    assert set(PAPER_PARAMETERS) <= set(names)              # including everything the paper needs
    for name in sorted(PAPER):                              # and everything our configs set
        assert set(load_parameter_file(CONFIG / f'{name}.yaml')) <= set(names), name
    for row, name in zip(rows, names):
        parameter = SCHEMA[name]
        assert parameter.description in row
        assert ('required' in row) == parameter.required
