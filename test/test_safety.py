"""
The optional safety features, off by default.

Drive saturation (plant.effort_limit) with the controller's anti-windup
(controller.effort_limit), hard joint stops (plant.position_limit_*) and the divergence bounds
(plant.state_bound, controller.torque_bound). Switched off, the paper's runs are bit-identical
to the plain blocks. The anti-windup is a per-arm choice, not a default: it keeps Example 1
bounded under a drive limit and costs Example 2 its tracking. Thresholds sit between the values
measured on the two sides, given beside them.
"""
from arm_ftc.analysis.run import load_run
from arm_ftc.blocks import (
    make_command_filter,
    make_controller,
    make_plant,
    make_reference,
    simulate,
)
from arm_ftc.cli import main
from arm_ftc.core.backlash import Backlash
from arm_ftc.core.closed_loop import SIGNALS
from arm_ftc.core.controller import BacksteppingController, SaturatingController
from arm_ftc.core.integrator import model_acceleration, rk4
from arm_ftc.core.models import make_model
from arm_ftc.core.plant import divergence, Plant
from arm_ftc.parameters import (
    ConfigError,
    from_parameter_file,
    load_config,
    parameters_of,
    resolve,
    SCHEMA,
    to_parameter_file,
)
from arm_ftc.runner import run_graph
from conftest import CONFIG
import numpy as np
import pytest

EXAMPLE1_START = [1.350884841043611, -1.6336281798666925]   # (0.43 pi, -0.52 pi)
# The model engine's runs: paper_loop integrates with its RK4. The MuJoCo engine's configs
# (example1_mujoco_*) agree with it to rounding, not to the bit (test/test_mujoco_engine.py).
PAPER_RUNS = sorted(p.stem for p in CONFIG.glob('*.yaml') if '_mujoco_' not in p.stem)


def config(name, **overrides):
    return load_config(CONFIG / f'{name}.yaml',
                       {key.replace('__', '.'): value for key, value in overrides.items()})


def run(name, **overrides):
    with np.errstate(all='ignore'):
        return simulate(config(name, **overrides))


def theta_drift(trajectory):
    theta = trajectory['theta_hat']
    return float(np.linalg.norm(theta - theta[0], axis=1).max())


def rms_ote(trajectory, start, end):
    window = (trajectory.t >= start) & (trajectory.t <= end)
    assert window.sum() > 100
    return float(np.sqrt(np.mean(trajectory.ote[window] ** 2)))


# -- Off by default: the paper's runs are unchanged ---------------------------------------------

def paper_loop(cfg, steps):
    """Run the closed loop of the plain blocks: backlash then RK4; no clipping, stops or bounds."""
    model, h = cfg.model, cfg['control_period']
    backlash = Backlash(cfg['plant.backlash.slope'], cfg['plant.backlash.right'],
                        cfg['plant.backlash.left'], cfg['plant.backlash.initial_output'])
    q, qd = cfg['plant.initial_position'].copy(), cfg['plant.initial_velocity'].copy()
    reference, command_filter, controller = make_reference(
        cfg), make_command_filter(cfg), make_controller(cfg)
    assert type(controller) is BacksteppingController
    out = {name: [] for name in ('q', 'qd', 'tau', 'psi', 'theta_hat', 'xi1')}
    for k in range(steps):
        xd, xd_dot = reference.evaluate((k * cfg.period_ns) / 1e9)
        out['theta_hat'].append(controller.theta_hat)
        out['xi1'].append(controller.xi1)
        alpha1 = controller.virtual_control(q, xd, xd_dot)
        x2c, x2c_dot = command_filter.step(alpha1)
        tau = controller.step(q, qd, alpha1, x2c, x2c_dot)
        psi = backlash.step(tau)
        out['q'].append(q)
        out['qd'].append(qd)
        out['tau'].append(tau)
        out['psi'].append(psi.copy())
        substeps = cfg['plant.substeps']
        q, qd = rk4(model_acceleration, q, qd, psi, h / substeps, substeps, model)
    return {name: np.array(values) for name, values in out.items()}


@pytest.mark.parametrize('name', PAPER_RUNS)
def test_defaults_leave_the_paper_runs_bit_identical(name):
    """Half a second of each run: the start-up transient, where the torques are largest."""
    cfg = config(name, duration=0.5)
    for parameter in ('plant.effort_limit', 'plant.position_limit_lower',
                      'plant.position_limit_upper', 'controller.effort_limit'):
        assert len(cfg[parameter]) == 0, parameter          # off
    trajectory = simulate(cfg)
    assert trajectory.stop_reason == '' and len(trajectory.t) == cfg.steps
    plain = paper_loop(cfg, cfg.steps)
    for signal, values in plain.items():
        np.testing.assert_array_equal(trajectory[signal], values, err_msg=signal)
    np.testing.assert_array_equal(trajectory['tau_applied'], trajectory['tau'])


def test_limits_that_never_act_change_nothing():
    """
    Give the same bits with limits switched on that are never reached.

    They take the other code paths (clipping, RK4 substep by substep with stop checks, the
    anti-windup controller).
    """
    base = config('example1_proposed', duration=1.0, plant__substeps=3)
    far = config('example1_proposed', duration=1.0, plant__substeps=3,
                 plant__effort_limit=[1e9, 1e9], controller__effort_limit=[1e9, 1e9],
                 plant__position_limit_lower=[-500.0, -500.0],
                 plant__position_limit_upper=[500.0, 500.0])
    assert isinstance(make_controller(far), SaturatingController)
    a, b = simulate(base), simulate(far)
    for name, _ in SIGNALS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


# -- Drive saturation ----------------------------------------------------------------------------

def plant_of(model_name='two_link', **limits):
    model = make_model(model_name)
    backlash = Backlash([1.0, 1.0], [1.0, 1.0], [-1.0, -1.0])
    return Plant(model, backlash, 0.001, 1, [0.0, 0.0], **limits)


def test_effort_limit_clips_before_the_backlash():
    plant = plant_of(effort_limit=[3.0, 5.0])
    psi = plant.step(np.array([10.0, -4.0]))
    np.testing.assert_array_equal(plant.tau_applied, [3.0, -4.0])
    np.testing.assert_array_equal(plant.saturated, [True, False])
    np.testing.assert_array_equal(psi, [2.0, -3.0])          # D (tau_applied - S), not D (10 - 1)
    psi = plant.step(np.array([-10.0, 7.0]))
    np.testing.assert_array_equal(plant.tau_applied, [-3.0, 5.0])
    np.testing.assert_array_equal(psi, [-2.0, 4.0])


def test_closed_loop_records_the_applied_torque():
    limit = 800.0
    tr = run('example1_proposed', duration=2.0, plant__effort_limit=[limit, limit])
    np.testing.assert_array_equal(tr['tau_applied'], np.clip(tr['tau'], -limit, limit))
    clipped = np.abs(tr['tau']) > limit
    assert 0 < clipped.any(axis=1).sum() < len(tr.t)          # the start-up transient saturates
    assert np.abs(tr['tau_applied']).max() == limit


# -- Anti-windup: measured, both ways ------------------------------------------------------------

def saturated_rows(trajectory, limit):
    """Mark the steps on which the anti-windup controller clipped: tau exactly on the limit."""
    return np.any(np.abs(trajectory['tau']) == limit, axis=1)


def assert_frozen_while_saturated(trajectory, limit):
    theta = trajectory['theta_hat']
    clipped = saturated_rows(trajectory, limit)[:-1]
    assert clipped.any()
    np.testing.assert_array_equal(theta[1:][clipped], theta[:-1][clipped])
    assert np.any(theta[1:][~clipped] != theta[:-1][~clipped])   # and it adapts otherwise


@pytest.mark.parametrize('limit', [
    600.0, *(pytest.param(limit, marks=pytest.mark.slow) for limit in (700.0, 800.0))])
def test_anti_windup_keeps_theta_hat_near_and_the_loop_bounded(limit):
    """
    Keep theta^ near theta^(0) under a drive limit that Example 1's start-up transient hits.

    Without anti-windup theta^ winds up (3.3x to 100x further from theta^(0)) and at 700 N m
    the loop diverges; with it theta^ is frozen on every clipped step and the loop tracks at
    every limit. 600 N m by default: the windup run tracks, with a smaller steady error; 700 and
    800 N m are `slow` (the windup run diverging is the tight limit's test, below).
    """
    limits = [limit, limit]
    windup = run('example1_proposed', duration=10.0, plant__effort_limit=limits)
    guarded = run('example1_proposed', duration=10.0, plant__effort_limit=limits,
                  controller__effort_limit=limits)
    assert guarded.stop_reason == '' and len(guarded.t) == 10000
    assert np.abs(guarded['tau']).max() == limit
    np.testing.assert_array_equal(guarded['tau_applied'], guarded['tau'])  # never asks for more
    assert_frozen_while_saturated(guarded, limit)
    assert theta_drift(guarded) < 10.0                        # measured 8.6-9.3
    assert rms_ote(guarded, 5.0, 10.0) < 0.02                 # measured 0.0080-0.0113
    assert theta_drift(windup) > 3.0 * theta_drift(guarded)   # measured 28.7, 961, 32.8
    if limit == 700.0:
        assert windup.stop_reason.startswith(
            'out-of-bounds torque at step 5045'), windup.stop_reason
    else:
        assert windup.stop_reason == ''
        # The price: theta^ learns less, and the steady error is larger (0.0047 vs 0.0113 at 600).
        assert rms_ote(windup, 5.0, 10.0) < rms_ote(guarded, 5.0, 10.0)


def test_anti_windup_under_a_tight_limit_freezes_theta_hat_and_stays_bounded():
    limits = [10.0, 10.0]
    windup = run('example1_proposed', duration=10.0, plant__effort_limit=limits)
    guarded = run('example1_proposed', duration=10.0, plant__effort_limit=limits,
                  controller__effort_limit=limits)
    assert windup.stop_reason.startswith('out-of-bounds torque at step 7770'), windup.stop_reason
    assert theta_drift(windup) > 1000.0                       # measured 1783
    assert guarded.stop_reason == '' and len(guarded.t) == 10000
    assert saturated_rows(guarded, 10.0).all()                # clipped on every step
    theta = guarded['theta_hat']
    np.testing.assert_array_equal(theta, np.broadcast_to(theta[0], theta.shape))
    assert np.abs(guarded['q']).max() < 10.0                  # measured 6.8 rad
    assert np.abs(guarded['qd']).max() < 20.0                 # measured 12.4 rad/s
    assert rms_ote(guarded, 5.0, 10.0) > 0.5                  # bounded, but it does not track


def test_anti_windup_costs_example2_its_tracking():
    """
    Lose the reference in Example 2 with the anti-windup: it freezes theta^ where it must learn.

    Example 2 starts at theta^ = theta/2 and saturates only in its start-up transient; the
    adaptation during that saturation is what moves theta^ to an estimate the limited drive can
    track with. Freezing it there keeps theta/2.
    """
    limits = [300.0, 90.0]
    windup = run('example2_proposed', duration=5.0, plant__effort_limit=limits)
    guarded = run('example2_proposed', duration=5.0, plant__effort_limit=limits,
                  controller__effort_limit=limits)
    assert windup.stop_reason == guarded.stop_reason == ''
    assert rms_ote(windup, 2.0, 5.0) < 0.005                  # measured 0.0020
    assert rms_ote(guarded, 2.0, 5.0) > 1.0                   # measured 47


# -- Hard stops ----------------------------------------------------------------------------------

def test_hard_stop_holds_and_lets_go():
    plant = plant_of(position_lower=[-0.2, -1.0], position_upper=[0.1, 1.0])
    for _ in range(500):                                      # push joint1 into its upper stop
        plant.step(np.array([30.0, 0.0]))
        assert plant.q[0] <= 0.1
    assert plant.q[0] == 0.1 and plant.qd[0] == 0.0           # resting on it, velocity zeroed
    for _ in range(1500):                                     # pull it back: it leaves the stop
        plant.step(np.array([-30.0, 0.0]))
        assert -0.2 <= plant.q[0] <= 0.1
    assert plant.q[0] == -0.2 and plant.qd[0] == 0.0          # and rests on the lower one
    assert np.all(np.abs(plant.q[1:]) <= 1.0)


@pytest.mark.parametrize('substeps', [1, 4])
def test_position_limits_hold_in_the_closed_loop(substeps):
    """The reference (amplitude 2 rad) runs past the stops; q never does (each is hit by 3 s)."""
    lower, upper = np.array([-1.5, -1.7]), np.array([1.5, 1.0])
    tr = run('example1_proposed', duration=4.0, plant__substeps=substeps,
             plant__position_limit_lower=lower.tolist(),
             plant__position_limit_upper=upper.tolist(),
             plant__effort_limit=[700.0, 700.0], controller__effort_limit=[700.0, 700.0])
    assert tr.stop_reason == ''
    q, qd = tr['q'], tr['qd']
    assert np.all(q >= lower) and np.all(q <= upper)
    at_upper, at_lower = q == upper, q == lower
    assert at_upper.any(axis=0).all() and at_lower.any(axis=0).all()   # every stop is hit
    assert np.all(qd[at_upper] <= 0.0) and np.all(qd[at_lower] >= 0.0)  # never moving into it
    assert np.any(q[:, 1] < upper[1] - 0.5)                   # and the arm leaves it again


# -- Divergence ----------------------------------------------------------------------------------

def test_divergence_reason_names_signal_joint_value_and_bound():
    names = ('joint1', 'joint2')
    assert divergence(3, 0.004, names, q=np.array([1.0, 2.0]), qd=np.array([999.0, -1000.0]),
                      state_bound=1000.0) == ''
    assert divergence(3, 0.004, names, q=np.zeros(2), qd=np.array([0.0, -1000.5]),
                      state_bound=1e3) == (
        'out-of-bounds plant state after step 3 (t = 0.004000 s): qd[joint2] = -1000.5 exceeds '
        'plant.state_bound = 1000')
    assert divergence(3, 0.003, names, tau=np.array([np.nan, 0.0]), torque_bound=1e6) == (
        'non-finite torque at step 3 (t = 0.003000 s): tau[joint1] = nan '
        '(controller.torque_bound = 1e+06)')


def test_example2_from_example1_start_stops_at_the_state_bound():
    cfg = config('example2_proposed', plant__initial_position=EXAMPLE1_START)
    tr = simulate(cfg)
    assert tr.stop_reason.startswith('out-of-bounds plant state after step 223 (t = 0.224000 s): '
                                     'qd[joint3] = '), tr.stop_reason
    assert tr.stop_reason.endswith('exceeds plant.state_bound = 1000')
    assert len(tr.t) == 224 and 0.1 < tr.t[-1] < 0.25
    for name, values in tr.signals.items():
        assert len(values) == len(tr.t) and np.all(np.isfinite(values)), name
    # The bound only moves the stop earlier: without it the state turns non-finite later.
    with np.errstate(all='ignore'):
        unbounded = simulate(config('example2_proposed', plant__initial_position=EXAMPLE1_START,
                                    plant__state_bound=1e300, controller__torque_bound=1e300))
    assert unbounded.stop_reason.startswith(
        'non-finite plant state after step 236'), unbounded.stop_reason
    np.testing.assert_array_equal(unbounded['q'][:224], tr['q'])


def test_torque_bound_stops_the_closed_loop_at_the_step_and_keeps_its_row():
    tr = run('example2_proposed', plant__initial_position=EXAMPLE1_START,
             controller__torque_bound=5000.0)
    k = len(tr.t) - 1
    assert tr.stop_reason.startswith(f'out-of-bounds torque at step {k} '), tr.stop_reason
    assert 'exceeds controller.torque_bound = 5000' in tr.stop_reason
    assert np.abs(tr['tau'][k]).max() > 5000.0 and np.abs(tr['tau'][:k]).max() <= 5000.0
    assert np.all(np.isnan(tr['psi'][k])) and np.all(
        np.isnan(tr['tau_applied'][k]))  # never applied
    for name, values in tr.signals.items():
        assert np.all(np.isfinite(values[:k])), name


# -- Parameters ----------------------------------------------------------------------------------

@pytest.mark.parametrize('overrides, message', [
    ({'plant.effort_limit': [1.0, 0.0]}, "'plant.effort_limit' = [1.0, 0.0]: must be > 0"),
    ({'plant.effort_limit': [1.0]}, 'must have one entry per joint'),
    ({'controller.effort_limit': [-5.0, 5.0]},
     "'controller.effort_limit' = [-5.0, 5.0]: must be > 0"),
    ({'plant.position_limit_lower': [0.0, -2.0], 'plant.position_limit_upper': [0.0, 2.0]},
     'lower must be < upper'),
    ({'plant.position_limit_lower': [1.4, -2.0]}, "'plant.initial_position' = [1.350884841043611"),
    ({'plant.position_limit_upper': [2.0, -1.7]}, "'plant.position_limit_upper' = [2.0, -1.7]"),
    ({'plant.state_bound': 0.0}, "'plant.state_bound' = 0.0: must be > 0"),
    ({'plant.state_bound': 1.0},
     "'plant.initial_position' = [1.350884841043611, -1.6336281798666925]: "
     "beyond 'plant.state_bound' = 1.0"),
    ({'controller.torque_bound': -1.0}, "'controller.torque_bound' = -1.0: must be > 0"),
])
def test_bad_safety_parameters_are_one_line_errors(overrides, message):
    with pytest.raises(ConfigError) as error:
        load_config(CONFIG / 'example1_proposed.yaml', overrides)
    assert message in str(error.value) and '\n' not in str(error.value)


def test_safety_parameters_round_trip_and_reach_the_plant_node():
    cfg = config('example1_proposed', plant__effort_limit=[
                 5.0, 6.0], plant__position_limit_lower=[-2.0, -2.0])
    again = resolve(load_yaml_text(to_parameter_file(cfg)))
    for name in ('plant.effort_limit', 'plant.position_limit_lower', 'plant.position_limit_upper',
                 'controller.effort_limit', 'plant.state_bound', 'controller.torque_bound'):
        np.testing.assert_array_equal(again[name], cfg[name], err_msg=name)
    assert len(again['plant.position_limit_upper']) == 0      # off stays off, not zeros
    plant = make_plant(again)
    assert plant.position_upper is None and list(plant.effort_limit) == [5.0, 6.0]
    # The plant checks the torque bound, so its node declares it; the controller owns it.
    assert SCHEMA['controller.torque_bound'] in parameters_of('plant')
    assert SCHEMA['controller.effort_limit'] not in parameters_of('plant')


def load_yaml_text(text):
    return from_parameter_file(text)


# -- The graph -----------------------------------------------------------------------------------

def assert_bag_equals_loop(recorded, oracle, skip=()):
    assert len(recorded.t) == len(oracle.t)
    for name, _ in SIGNALS:
        if name in skip:
            continue
        graph, loop = recorded[name], oracle[name]
        if name in ('psi', 'tau_applied'):  # the bag's psi_k comes with the next step's state
            graph, loop = graph[:-1], loop[:-1]
        np.testing.assert_array_equal(graph, loop, err_msg=name)


def test_sim_stops_at_the_state_bound_exits_1_and_keeps_a_complete_bag(tmp_path, capfd):
    """
    `arm-ftc sim` names the divergence, returns 1 and leaves the bag of every step before it.

    main's status is the process's (cli's __main__ exits with it); the summary line is the
    graph's result: its step count and fault.
    """
    params = tmp_path / 'diverging.yaml'
    params.write_text(to_parameter_file(config('example2_proposed',
                                               plant__initial_position=EXAMPLE1_START)))
    status = main(['sim', '--params-file', str(params), '--output', str(tmp_path / 'bag')])
    out, err = capfd.readouterr()
    assert status == 1, err
    summary = next(line for line in out.splitlines() if 'FAULT: ' in line)
    fault = summary.split('FAULT: ', 1)[1]
    assert fault.startswith('plant: out-of-bounds plant state after step 223 '
                            '(t = 0.224000 s): qd[joint3] = '), fault
    assert summary.startswith('steps 224 '), summary
    recorded = load_run(tmp_path / 'bag')
    assert len(recorded.t) == 224
    for name, values in recorded.signals.items():
        # the last psi is never sent (load_run)
        values = values[:-1] if name == 'psi' else values
        assert np.all(np.isfinite(values)), name
    oracle = simulate(config('example2_proposed', plant__initial_position=EXAMPLE1_START))
    assert fault == 'plant: ' + oracle.stop_reason
    assert_bag_equals_loop(recorded, oracle)


def test_graph_stops_at_the_torque_bound(config_path, tmp_path):
    overrides = {'plant.initial_position': EXAMPLE1_START, 'controller.torque_bound': 5000.0}
    result = run_graph(config_path('example2_proposed'), overrides, output=tmp_path / 'bag')
    oracle = run('example2_proposed', plant__initial_position=EXAMPLE1_START,
                 controller__torque_bound=5000.0)
    assert result.fault == 'plant: ' + oracle.stop_reason
    assert result.steps == len(oracle.t) - 1                 # the offending torque was not applied
    assert_bag_equals_loop(load_run(tmp_path / 'bag'), oracle)


def test_graph_with_limits_equals_the_closed_loop(config_path, tmp_path):
    limits = {'plant.effort_limit': [700.0, 700.0], 'controller.effort_limit': [700.0, 700.0],
              'plant.position_limit_lower': [-1.5, -1.7], 'plant.position_limit_upper': [1.5, 1.0],
              'duration': 0.5}
    result = run_graph(config_path('example1_proposed'), limits, output=tmp_path / 'bag')
    assert not result.fault and result.steps == 500
    oracle = simulate(config('example1_proposed', **
                      {k.replace('.', '__'): v for k, v in limits.items()}))
    assert_bag_equals_loop(load_run(tmp_path / 'bag'), oracle)
    assert result.nodes['plant'].saturated_steps == 0        # the controller clips first
    assert np.any(oracle['q'] == [1.5, 1.0])                 # and a stop was reached (step 228)


def test_plant_node_counts_its_saturated_steps(config_path):
    result = run_graph(config_path('example1_proposed'), {'plant.effort_limit': [700.0, 700.0],
                                                          'duration': 0.5})
    oracle = run('example1_proposed', plant__effort_limit=[700.0, 700.0], duration=0.5)
    clipped = int(np.any(oracle['tau_applied'] != oracle['tau'], axis=1).sum())  # from step 278
    assert clipped > 0 and result.nodes['plant'].saturated_steps == clipped
