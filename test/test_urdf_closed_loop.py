"""
Examples 1 and 2 from their URDFs, and the six-joint PUMA 560, on the ROS-free closed loop.

The fast tests compare short runs with the closed-form ones. The paper's claims over whole 20 s
runs take minutes on two cores: they are marked `slow` and run with ARM_FTC_SLOW=1.

Measured at the time of writing (h = 1 ms, steady = t >= 5 s, 20 s runs):
  Example 1 from its URDF: the closed-form run to 1e-15 rad over 2 s and 1e-12 over 5 s; the
    loop amplifies that rounding difference to 1e-6 rad by 10 s and 3e-4 by 20 s. Steady RMS
    (t >= 5 s): proposed 0.01948 as the closed form's, baselines 0.142, 0.0693, 0.0400 rad.
  Example 2 proposed, steady RMS / steady max OTE (rad): from its URDF 0.002289 / 0.01247;
    closed form with q(0) as given and moved by +-1e-12, +-1e-10 rad: 0.002264-0.002314 /
    0.01197-0.01292.
  Six joints: proposed 0.00044; baselines I 0.0066, II 0.0029, III 0.0020 rad.
"""
from arm_ftc.blocks import simulate
from arm_ftc.parameters import load_parameter_file, resolve
from conftest import CONFIG, process_pool_map, shipped_run
import numpy as np
import pytest


@pytest.fixture(scope='module')
def example1_urdf():
    """Run Example 1 from its URDF for 3.5 s; its first 1.5 s are the 1.5 s run."""
    return shipped_run('example1_urdf_proposed', duration=3.5)


def test_example1_from_its_urdf_is_the_closed_form_run(example1_urdf):
    closed = shipped_run('example1_proposed', duration=1.5)
    for signal in ('q', 'qd', 'tau', 'theta_hat'):
        np.testing.assert_allclose(example1_urdf[signal][:1500], closed[signal], rtol=0,
                                   atol=1e-9, err_msg=signal)


def test_example2_from_its_urdf_starts_as_the_closed_form_run():
    """
    Stay within 1e-8 rad of the closed-form run over the first half second.

    The proposed run is sensitive: q(0) moved by 1e-12 moves its steady RMS by ~1 %, and
    theta^(0) = theta / 2 differs from the closed-form file's 11 digits by ~1e-11.
    """
    urdf = shipped_run('example2_urdf_proposed', duration=0.5)
    closed = shipped_run('example2_proposed', duration=0.5)
    np.testing.assert_allclose(urdf['q'], closed['q'], rtol=0, atol=1e-8)
    np.testing.assert_allclose(urdf['tau'], closed['tau'], rtol=1e-6, atol=1e-6)


def test_example1_from_its_urdf_settles_within_3_s(example1_urdf):
    trajectory = example1_urdf
    assert trajectory.ote[0] > 3.0
    assert trajectory.ote[trajectory.t >= 3.0].max() < 0.1


def test_six_joints_track_from_the_start():
    trajectory = shipped_run('puma560_six_proposed', duration=1.0)
    assert trajectory.ote.max() < 0.02
    assert np.abs(trajectory['tau']).max() < 500.0


def _steady(name, delta=0.0):
    given = load_parameter_file(CONFIG / f'{name}.yaml')
    given['plant.initial_position'] = (np.array(given['plant.initial_position']) +
                                       delta).tolist()
    trajectory = simulate(resolve(given))
    assert trajectory.stop_reason == '', (name, trajectory.stop_reason)
    ote = trajectory.ote
    window = trajectory.t >= 5.0
    settled = ote[trajectory.t >= 3.0].max() < 0.1
    return float(np.sqrt(np.mean(ote[window] ** 2))), float(ote[window].max()), settled


@pytest.mark.slow
def test_example1_claims_hold_from_its_urdf():
    names = [f'example1_urdf_{run}'
             for run in ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3')]
    (proposed, _, settled), *baselines = process_pool_map(_steady, names)
    assert settled
    assert all(proposed < rms for rms, _, _ in baselines), (proposed, baselines)


@pytest.mark.slow
def test_example2_from_its_urdf_is_within_the_spread_of_q0():
    deltas = (0.0, 1e-12, -1e-12, 1e-10, -1e-10)
    names = ['example2_proposed'] * len(deltas) + ['example2_urdf_proposed']
    *closed, urdf = process_pool_map(_steady, names, deltas + (0.0,))
    for index, what in ((0, 'steady RMS'), (1, 'steady max')):
        values = [c[index] for c in closed]
        assert min(values) <= urdf[index] <= max(values), (what, urdf[index], values)


@pytest.mark.slow
def test_six_joints_proposed_beats_every_baseline():
    names = [f'puma560_six_{run}'
             for run in ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3')]
    (proposed, _, _), *baselines = process_pool_map(_steady, names)
    assert all(proposed < rms for rms, _, _ in baselines), (proposed, baselines)
