"""
plant.engine: mujoco wired in: the ROS-free loop and the graph step MuJoCo, to the bit alike.

The fast tests run a second or less. The paper's claims for Example 1 over whole 20 s runs on
the MuJoCo plant are marked `slow`. Measured (h = 1 ms, steady = t >= 5 s, 20 s runs): see
docs/mujoco.md.
"""
from arm_ftc.analysis.report import format_run, load
from arm_ftc.analysis.run import load_run, run_parameters
from arm_ftc.blocks import make_plant, simulate
from arm_ftc.core.mujoco_plant import MujocoPlant
from arm_ftc.parameters import ConfigError, load_parameter_file, resolve
from arm_ftc.runner import run_graph
from conftest import assert_signals_equal, CONFIG, mcap_bytes, process_pool_map, shipped_config
from conftest import shipped_run
import numpy as np
import pytest

RUNS = ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3')


@pytest.mark.parametrize('run', RUNS)
def test_example1_mujoco_configs_are_the_urdf_ones_with_engine_mujoco(run):
    mujoco = load_parameter_file(CONFIG / f'example1_mujoco_{run}.yaml')
    urdf = load_parameter_file(CONFIG / f'example1_urdf_{run}.yaml')
    engine = {name: mujoco.pop(name) for name in list(mujoco) if name.startswith('plant.mujoco')}
    assert mujoco.pop('plant.engine') == 'mujoco'
    assert engine == {'plant.mujoco.integrator': 'RK4', 'plant.mujoco.damping': [],
                      'plant.mujoco.frictionloss': [], 'plant.mujoco.armature': []}
    assert mujoco == urdf


def test_example1_on_mujoco_is_the_model_plants_run():
    """RK4 at the same step, nothing added: the engines agree to rounding, closed loop too."""
    cfg = shipped_config('example1_mujoco_proposed', duration=1.0)
    assert isinstance(make_plant(cfg), MujocoPlant)
    mujoco = simulate(cfg)
    model = shipped_run('example1_urdf_proposed', duration=1.0)
    for signal in ('q', 'qd', 'tau', 'theta_hat'):
        np.testing.assert_allclose(mujoco[signal], model[signal], rtol=0, atol=1e-9,
                                   err_msg=signal)


@pytest.mark.parametrize('name, duration', [('example1_proposed', 1.0),
                                            ('example2_proposed', 0.5)])
def test_a_closed_form_runs_on_its_shipped_urdf(name, duration):
    """Two-link and PUMA shoulder-elbow (locked joints, motor inertia as armature)."""
    mujoco = shipped_run(name, duration=duration, **{'plant.engine': 'mujoco'})
    model = shipped_run(name, duration=duration)
    np.testing.assert_allclose(mujoco['q'], model['q'], rtol=0, atol=1e-8)
    np.testing.assert_allclose(mujoco['tau'], model['tau'], rtol=1e-6, atol=1e-6)


def test_joint_parameters_reach_mujoco():
    cfg = shipped_config('puma560_six_proposed', **{
        'plant.engine': 'mujoco', 'plant.mujoco.integrator': 'implicitfast',
        'plant.mujoco.damping': [1.0] * 6, 'plant.mujoco.frictionloss': [0.5] * 6})
    plant = make_plant(cfg)
    assert plant.integrator == 'implicitfast'
    parameters = plant.joint_parameters
    np.testing.assert_array_equal(parameters['damping'], np.ones(6))
    np.testing.assert_array_equal(parameters['frictionloss'], np.full(6, 0.5))
    # armature empty: the model's, urdf.armature (the closed form's motor inertia)
    np.testing.assert_array_equal(parameters['armature'], cfg['urdf.armature'])
    trajectory = simulate(cfg, steps=300)
    assert trajectory.stop_reason == '' and trajectory.ote.max() < 0.05


# Example 1 on MuJoCo with a joint parameter MuJoCo adds, run twice as a graph (`example1_bags`).
EXAMPLE1_GRAPH = {'duration': 0.3, 'plant.mujoco.frictionloss': [0.3, 0.3]}


@pytest.fixture(scope='module')
def example1_bags(tmp_path_factory):
    """Return the folder of two graph runs of one configuration, first/bag and second/bag."""
    folder = tmp_path_factory.mktemp('example1_mujoco')
    for attempt in ('first', 'second'):
        result = run_graph(str(CONFIG / 'example1_mujoco_proposed.yaml'), EXAMPLE1_GRAPH,
                           output=folder / attempt / 'bag')
        assert not result.fault and result.steps == 300
    return folder


def assert_graph_equals_closed_loop(bag, steps, integrator):
    parameters = run_parameters(bag)
    assert parameters['plant.engine'] == 'mujoco'
    metrics = load(bag).metrics
    assert metrics.engine == f'mujoco {integrator}'
    assert f'plant engine mujoco {integrator},' in format_run(metrics).splitlines()[0]
    recorded = load_run(bag)
    oracle = simulate(resolve(parameters))
    assert len(recorded.t) == len(oracle.t) == steps
    assert_signals_equal(recorded, oracle)


def test_example1_graph_equals_closed_loop_to_the_bit(example1_bags):
    assert_graph_equals_closed_loop(example1_bags / 'first' / 'bag', 300, 'RK4')


def test_six_joint_graph_equals_closed_loop_to_the_bit(config_path, tmp_path):
    overrides = {'duration': 0.3, 'plant.engine': 'mujoco', 'plant.mujoco.damping': [0.5] * 6,
                 'plant.mujoco.frictionloss': [0.2] * 6, 'plant.mujoco.integrator': 'implicitfast'}
    result = run_graph(config_path('puma560_six_proposed'), overrides, output=tmp_path / 'bag')
    assert not result.fault and result.steps == 300
    assert_graph_equals_closed_loop(tmp_path / 'bag', 300, 'implicitfast')


def test_same_configuration_same_bag(example1_bags):
    assert mcap_bytes(example1_bags / 'first' / 'bag') == mcap_bytes(
        example1_bags / 'second' / 'bag')


MJCF_WRONG_JOINTS = """<mujoco><worldbody><body name="l1"><joint name="shoulder" axis="0 0 1"/>
<inertial pos="1 0 0" mass="1" diaginertia="0.1 0.1 0.1"/></body></worldbody></mujoco>"""


@pytest.mark.parametrize('overrides, message', [
    ({'plant.engine': 'bullet'}, "parameter 'plant.engine' = 'bullet': must be one of model, "
                                 'mujoco'),
    ({'plant.mujoco.integrator': 'rk4'}, "parameter 'plant.mujoco.integrator' = 'rk4': must be "
                                         'one of RK4, implicitfast, implicit, Euler'),
    ({'plant.mujoco.damping': [1.0]}, "parameter 'plant.mujoco.damping' = [1.0]: must have one "
                                      'entry per joint (2 for model UrdfArm)'),
    ({'plant.mujoco.armature': [1.0, -1.0]}, "parameter 'plant.mujoco.armature' = [1.0, -1.0]: "
                                             'must be >= 0'),
    ({'plant.mujoco.mjcf': 'no/such/arm.xml'}, "parameter 'plant.mujoco.mjcf' = "
                                               "'no/such/arm.xml': no such file"),
    ({'plant.mujoco.mjcf': 'WRONG'}, "parameter 'plant.mujoco.mjcf' = 'WRONG': the MuJoCo model "
                                     "has no joint 'joint1' (plant.engine mujoco)"),
])
def test_bad_engine_parameters_are_one_line(overrides, message, tmp_path):
    if overrides.get('plant.mujoco.mjcf') == 'WRONG':
        (tmp_path / 'arm.xml').write_text(MJCF_WRONG_JOINTS)
        overrides = {'plant.mujoco.mjcf': str(tmp_path / 'arm.xml')}
        message = message.replace("'WRONG'", repr(str(tmp_path / 'arm.xml')))
    with pytest.raises(ConfigError) as error:
        shipped_config('example1_mujoco_proposed', **overrides)
    assert str(error.value).startswith(message), str(error.value)
    assert '\n' not in str(error.value)


def _steady(name):
    trajectory = shipped_run(name)
    ote, t = trajectory.ote, trajectory.t
    window = t >= 5.0
    return (float(np.sqrt(np.mean(ote[window] ** 2))), float(ote[window].max()),
            bool(ote[t >= 3.0].max() < 0.1))


@pytest.mark.slow
def test_example1_claims_hold_on_the_mujoco_plant():
    names = [f'example1_mujoco_{run}' for run in RUNS]
    (proposed, _, settled), *baselines = process_pool_map(_steady, names)
    assert settled
    assert all(proposed < rms for rms, _, _ in baselines), (proposed, baselines)


def test_the_mujoco_bench_measures_every_row(tmp_path):
    """A smoke run of `python -m arm_ftc.benchmark.mujoco`: the rows and ratios it reports."""
    from arm_ftc.benchmark.mujoco import format_result, measure
    result = measure(CONFIG, duration=0.02, repeats=1, work=tmp_path)
    assert set(result['time_per_step_us']) == {
        'two_plant_model', 'two_plant_mujoco', 'six_plant_model', 'six_plant_mujoco',
        'six_core_mujoco', 'six_graph_mujoco', 'six_core_model', 'six_graph_model'}
    assert all(value > 0 for value in result['time_per_step_us'].values())
    assert set(result['ratios']) == {'two_mujoco_plant_to_model_plant',
                                     'six_mujoco_plant_to_model_plant',
                                     'mujoco_graph_to_mujoco_core', 'model_graph_to_model_core'}
    # the CPU time beside the wall time, and what the graph adds per step, for either engine
    assert set(result['cpu_ratios']) == {'mujoco_graph_to_mujoco_core',
                                         'model_graph_to_model_core'}
    assert all(value > 0 for value in result['cpu_time_per_step_us'].values())
    assert set(result['graph_overhead_us']) == {'model', 'mujoco'}
    text = format_result(result)
    assert 'six joints, plant alone, MuJoCo engine' in text
    assert 'mujoco_graph_to_mujoco_core' in text and 'target <= 2.5' in text
