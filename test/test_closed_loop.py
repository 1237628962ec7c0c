"""
The paper's closed-loop claims, as our issue states them, on the ROS-free closed loop.

Steady RMS is the RMS of the OTE from 5 s to the end of a run at h = 1 ms unless named. Example
2's runs are the paper's 20 s: its proposed controller's error comes in bursts, and its ordering
against baseline case III turns over a shorter window. Example 1's claims hold by 10 s with wide
margins (the proposed controller below a third of the best baseline's steady RMS), so the
default suite asserts them on 10 s runs and `test_example1_claims_over_the_paper_s_20_s_runs`
(slow) on the paper's 20 s. Every run is simulated once per session, whichever xdist worker asks
first (`run`). The measured values and what they mean are in docs/fidelity.md.
"""
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from arm_ftc.blocks import simulate
from arm_ftc.parameters import load_config
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'
EXAMPLE1_START = [1.350884841043611, -1.6336281798666925]   # (0.43 pi, -0.52 pi)
HELD_INPUT = {'command_filter__x2c_dot_sample': 'held_input'}
CASES = ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3')
SHORT = {'duration': 10.0}  # Example 1's runs in the default suite (module docstring)
R200 = {'command_filter__r1': [200.0, 200.0], 'command_filter__r2': [200.0, 200.0]}
VARIANTS = {  # a run's key: (configuration, overrides); a key not listed is a configuration
    'example2_proposed_r200': ('example2_proposed', {**R200, **SHORT}),
    **{f'example2_{case}_held_input': (f'example2_{case}', HELD_INPUT) for case in CASES},
    **{f'example1_{case}': (f'example1_{case}', SHORT) for case in CASES},
    **{f'example1_{case}_held_input': (f'example1_{case}', {**HELD_INPUT, **SHORT})
       for case in CASES},
}


def config(name, **overrides):
    return load_config(CONFIG / f'{name}.yaml',
                       {key.replace('__', '.'): value for key, value in overrides.items()})


def steady_rms(trajectory, start=5.0, end=20.0):
    window = (trajectory.t >= start) & (trajectory.t <= end)
    assert window.sum() > 1000
    return float(np.sqrt(np.mean(trajectory.ote[window] ** 2)))


def full_run(key, **overrides):
    name, variant = VARIANTS.get(key, (key, {}))
    cfg = config(name, **{**variant, **overrides})
    trajectory = simulate(cfg)
    assert trajectory.stop_reason == '', (key, trajectory.stop_reason)
    assert len(trajectory.t) == cfg.steps
    return trajectory


@pytest.fixture(scope='session')
def run(shared):
    """Give each test the Trajectory of a run by its key (VARIANTS), made once per session."""
    return lambda key: shared(f'closed_loop_{key}', lambda _folder: full_run(key))


# -- Example 1: the two-link arm (10 s runs; the paper's 20 s in the slow test below) ----------

def assert_tracks_within_3_s(tr):
    assert tr.ote[0] > 3.0                     # starts far away: ||(0.43 pi, -0.52 pi - 2)||
    assert tr.ote[tr.t >= 3.0].max() < 0.1     # below 0.1 rad by 3 s, never above afterwards


def test_example1_proposed_tracks_within_3_s(run):
    assert_tracks_within_3_s(run('example1_proposed'))


@pytest.mark.parametrize('case', [1, 2, 3])
def test_example1_proposed_beats_baseline(run, case):
    proposed = steady_rms(run('example1_proposed'))
    baseline = steady_rms(run(f'example1_baseline_case{case}'))
    assert proposed < baseline, (proposed, baseline)


def _example1_20_s(key):
    trajectory = full_run(key, duration=20.0)
    return trajectory if key == 'example1_proposed' else steady_rms(trajectory)


@pytest.mark.slow
def test_example1_claims_over_the_paper_s_20_s_runs():
    """Example 1's claims of this module over the paper's whole 20 s runs, steady RMS 5-20 s."""
    keys = [f'example1_{case}{reading}' for reading in ('', '_held_input') for case in CASES]
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context('spawn')) as pool:
        proposed, *baselines, held, held_case1, held_case2, held_case3 = pool.map(
            _example1_20_s, keys)
    assert_tracks_within_3_s(proposed)
    assert all(steady_rms(proposed) < rms for rms in baselines), (proposed, baselines)
    assert all(held < rms for rms in (held_case1, held_case2, held_case3))


# -- Example 2: PUMA 560 shoulder and elbow ----------------------------------------------------

def test_example2_proposed_tracks(run):
    tr = run('example2_proposed')
    assert steady_rms(tr) < 0.005
    assert tr.ote[tr.t >= 1.0].max() < 0.02


@pytest.mark.parametrize('case', [1, 2])
def test_example2_proposed_beats_baseline(run, case):
    proposed = steady_rms(run('example2_proposed'))
    baseline = steady_rms(run(f'example2_baseline_case{case}'))
    assert proposed < baseline, (proposed, baseline)


def _example2_steady_rms(name, control_period):
    trajectory = simulate(config(name, control_period=control_period))
    assert trajectory.stop_reason == '', (name, trajectory.stop_reason)
    return steady_rms(trajectory)


@pytest.mark.slow
def test_example2_proposed_beats_case3_in_the_step_size_limit():
    """
    The paper's Example 2 ordering holds for the continuous-time loop the paper analyses.

    The proposed controller converges slowly in h (x2c' read right after alpha1's jump has an
    error of about r1 (|alpha1'| h / 2)^(1/2), core/command_filter.py) and pulls ahead of case
    III only well below 1 ms. Asserted at 0.1 ms, the largest step at which it is ahead in every
    start tried: two runs of 200,000 steps, side by side, hence `slow` (make test-slow).
    Its margin there is small (docs/fidelity.md); should a change of the floating-point order
    flip it, check at 0.0125 ms before concluding.
    """
    names = ('example2_proposed', 'example2_baseline_case3')
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context('spawn')) as pool:
        proposed, case3 = pool.map(_example2_steady_rms, names, (1e-4, 1e-4))
    assert proposed < case3, (proposed, case3)


def test_example2_known_gap_case3_beats_proposed_at_1_ms(run):
    """
    At the default h = 1 ms baseline case III beats the proposed controller: a known gap.

    The paper claims the proposed controller beats every baseline. At 1 ms with the paper's
    r1 = r2 = 80 case III (k1 = k2 = 100) has the lower steady RMS; in the step-size limit the
    order turns (previous test). The gap comes with alpha1's finite-time term phi1
    sig^gamma(v1), not Lipschitz at v1 = 0, which a 1 ms sample resolves worst; the
    investigation is in docs/fidelity.md. If this test fails, the behaviour changed: either the
    gap closed at 1 ms (turn this into "proposed < case III") or something else moved the
    numbers.
    """
    proposed = steady_rms(run('example2_proposed'))
    case3 = steady_rms(run('example2_baseline_case3'))
    assert proposed > 1.1 * case3, (proposed, case3)   # a gap beyond the metric's spread
    assert proposed < 1.5 * case3, (proposed, case3)   # a gap, not a breakdown


@pytest.mark.parametrize('case, issue_figure', [
    pytest.param(1, 0.009, marks=pytest.mark.slow), (3, 0.0023)])
def test_example2_issue_baseline_figures_follow_the_identity_leakage(case, issue_figure):
    """
    Reproduce the issue's Example 2 baseline figures with the other reading of (17).

    The figures came from a monolithic explicit-Euler run; theta^' = -Gamma Y^T v2 - 2 rho
    theta^ (controller.leakage: identity) gives them to within 10 %, the default reading does
    not (docs/fidelity.md). Case III's (measured 0.00229) by default, case I's (0.00860) `slow`.
    """
    trajectory = simulate(config(f'example2_baseline_case{case}', controller__leakage='identity'))
    assert trajectory.stop_reason == ''
    assert abs(steady_rms(trajectory) / issue_figure - 1) < 0.1, steady_rms(trajectory)


@pytest.mark.parametrize('example, case', [
    (1, 1), (1, 2), (1, 3), (2, 3),
    *(pytest.param(2, c, marks=pytest.mark.slow) for c in (1, 2))])
def test_with_x2c_dot_before_the_jump_the_proposed_controller_beats_every_baseline(run, example,
                                                                                   case):
    """
    With x2c' read before alpha1's jump, the paper's ordering holds in both examples.

    command_filter.x2c_dot_sample: held_input reads x2c' = l1 with alpha1_k-1. At h = 1 ms the
    two readings bracket the h -> 0 limit from opposite sides and neither is the closer in both
    examples, so the default stays the literal reading of (15) (docs/fidelity.md). In Example 2
    case III is the close one (0.00175 against 0.00193 rad); cases I and II, 1.6 and 3.8 times
    the proposed RMS, are `slow`.
    """
    proposed = steady_rms(run(f'example{example}_proposed_held_input'))
    baseline = steady_rms(run(f'example{example}_baseline_case{case}_held_input'))
    assert proposed < baseline, (proposed, baseline)


def test_example2_faster_filter_beats_case3(run):
    """
    With r1 = r2 = 200 (not the paper's 80) the proposed controller beats baseline case III.

    Over 5-10 s of a 10 s run, against 5-10 s of the others' (measured 0.00023 against 0.00203
    and, for r1 = r2 = 80, 0.00185 rad; over 5-20 s 0.00032, 0.00186, 0.00230).
    """
    proposed = steady_rms(run('example2_proposed_r200'), 5.0, 10.0)
    case3 = steady_rms(run('example2_baseline_case3'), 5.0, 10.0)
    assert proposed < case3, (proposed, case3)
    assert proposed < 0.5 * steady_rms(run('example2_proposed'), 5.0, 10.0)


def test_example2_diverges_from_example1_start():
    """
    Stop Example 2 from Example 1's start where the state leaves plant.state_bound.

    Example 2's gains drive alpha1 beyond 150 rad/s there and the loop diverges; the run ends
    with a stop reason and only finite rows (but psi of the last row, never applied).
    """
    cfg = config('example2_proposed', plant__initial_position=EXAMPLE1_START)
    with np.errstate(all='ignore'):
        tr = simulate(cfg)
    assert tr.stop_reason.startswith('out-of-bounds plant state after step'), tr.stop_reason
    assert 'exceeds plant.state_bound' in tr.stop_reason
    assert 0 < len(tr.t) < 1000 < cfg.steps
    assert np.abs(tr['alpha1'][0]).max() > 150.0
    for name, values in tr.signals.items():
        assert len(values) == len(tr.t), name
        assert np.all(np.isfinite(values[:-1])), name
    assert np.abs(tr['tau'][-1]).max() > 100 * np.abs(tr['tau'][0]).max()  # running away


def test_determinism(run):
    """Two runs of one configuration are bit-identical, and equal to the prefix of a longer run."""
    cfg = config('example2_proposed', duration=3.0)
    a, b = simulate(cfg), simulate(cfg)
    full = run('example2_proposed')
    k = len(a.t)
    assert k == 3000
    np.testing.assert_array_equal(a.t, b.t)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        np.testing.assert_array_equal(a[name], full[name][:k], err_msg=name)


@pytest.mark.parametrize('periods', [
    (0.002, 0.001, 0.0005),
    pytest.param((0.002, 0.001, 0.0005, 0.00025), marks=pytest.mark.slow),
], ids=['to_0.5_ms', 'to_0.25_ms'])
def test_step_size_convergence_example1(run, periods):
    """
    Change the steady RMS by shrinking amounts as h halves: 2, 1, 0.5, 0.25 ms.

    Halving the control period with every substep count fixed halves every internal step
    (plant RK4, command filter, compensation). The steady RMS here is over 5-10 s of a 10 s
    run, the study the issue asks for; over 5-20 s of the 20 s runs the changes are not
    monotone (tools/convergence_study.py, docs/fidelity.md). The default suite halves h twice;
    the issue's third halving, to 0.25 ms (40,000 steps), is `slow`. Measured: RMS 0.01015,
    0.01127, 0.01216, 0.01296 rad, changes 1.12e-3, 0.89e-3, 0.81e-3.
    """
    rms = []
    for h in periods:
        if h == 0.001:
            tr = run('example1_proposed')      # the 10 s run
            tr_rms = steady_rms(tr, 5.0, 10.0 - 1e-9)
        else:
            cfg = config('example1_proposed', control_period=h, duration=10.0)
            tr = simulate(cfg)
            assert tr.stop_reason == '' and len(tr.t) == cfg.steps
            tr_rms = steady_rms(tr, 5.0, 10.0)
        rms.append(tr_rms)
    diffs = np.abs(np.diff(rms))
    assert np.all(diffs[1:] < diffs[:-1]), (rms, diffs)
    assert diffs[-1] < 0.1 * rms[-1], (rms, diffs)   # and small against the value itself
