"""The paper's closed-loop claims, as our issue states them, on the ROS-free closed loop.

Every full 20 s run is made once per module (`run` below memoises by name); the whole file takes
~40 s on two cores.

Measured at the time of writing (h = 1 ms, steady RMS = RMS of OTE over 5-20 s):
  Example 1: proposed 0.0197; baselines I 0.142, II 0.0693, III 0.0400 rad.
  Example 2: proposed 0.00228; baselines I 0.00637, II 0.00279, III 0.00186 rad;
             proposed with r1 = r2 = 200: 0.00032 rad.
  Example 2 at h = 0.1 ms (converged: 0.05 ms changes it by < 0.4 %): proposed 0.001874;
             baselines I 0.00650, II 0.00282, III 0.001885 rad.
"""
from pathlib import Path

from arm_ftc.blocks import simulate
from arm_ftc.parameters import load_config
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'
EXAMPLE1_START = [1.350884841043611, -1.6336281798666925]   # (0.43 pi, -0.52 pi)


def config(name, **overrides):
    return load_config(CONFIG / f'{name}.yaml',
                       {key.replace('__', '.'): value for key, value in overrides.items()})


def steady_rms(trajectory, start=5.0, end=20.0):
    window = (trajectory.t >= start) & (trajectory.t <= end)
    assert window.sum() > 1000
    return float(np.sqrt(np.mean(trajectory.ote[window] ** 2)))


_RUNS = {}


@pytest.fixture(scope='module')
def run():
    """run(key) -> Trajectory, each distinct run simulated once per module."""
    variants = {
        'example2_proposed_r200': ('example2_proposed', {'command_filter__r1': [200.0, 200.0],
                                                         'command_filter__r2': [200.0, 200.0]}),
    }

    def get(key):
        if key not in _RUNS:
            name, overrides = variants.get(key, (key, {}))
            cfg = config(name, **overrides)
            trajectory = simulate(cfg)
            assert trajectory.stop_reason == '', (key, trajectory.stop_reason)
            assert len(trajectory.t) == cfg.steps
            _RUNS[key] = trajectory
        return _RUNS[key]

    yield get
    _RUNS.clear()


# -- Example 1: the two-link arm ---------------------------------------------------------------

def test_example1_proposed_tracks_within_3_s(run):
    tr = run('example1_proposed')
    assert tr.ote[0] > 3.0                     # starts far away: ||(0.43 pi, -0.52 pi - 2)||
    assert tr.ote[tr.t >= 3.0].max() < 0.1     # below 0.1 rad by 3 s, never above afterwards


@pytest.mark.parametrize('case', [1, 2, 3])
def test_example1_proposed_beats_baseline(run, case):
    proposed = steady_rms(run('example1_proposed'))
    baseline = steady_rms(run(f'example1_baseline_case{case}'))
    assert proposed < baseline, (proposed, baseline)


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


def test_example2_proposed_beats_case3_in_the_step_size_limit():
    """The paper's Example 2 ordering holds for the continuous-time loop, the one the paper
    analyses, but the proposed controller converges slowly in h and only pulls ahead of case III
    well below 1 ms. Steady RMS (5-20 s) in rad, proposed / case III, a range over q(0) as given
    and moved by 1e-12 and 1e-10 rad (tools/convergence_study.py, README "Results"):

        h = 1 ms     0.00228-0.00230 / 0.00186    h = 0.1 ms    0.00187-0.00188 / 0.00189
            0.5 ms   0.00204-0.00206 / 0.00187        0.05 ms   0.00185-0.00187 / 0.00189
            0.25 ms  0.00178-0.00191 / 0.00188        0.025 ms  0.00178-0.00185 / 0.00189
            0.125 ms 0.00188-0.00190 / 0.00188        0.0125 ms 0.00176-0.00183 / 0.00189

    (I 0.00650 and II 0.00282 at 0.1 ms; at 6.25 us either reading of x2c' gives 0.00176.) The
    proposed controller's error comes in irregular bursts, so a 1e-12 change moves its RMS by up
    to 7 %; case III's does not move. From 0.1 ms down the proposed RMS is below case III's in
    every run: by 0.4-0.6 % at 0.1 ms (and in two more starts, 2e-12 and 1e-11), by 3-7 % at
    0.0125 ms. The slow convergence is that of x2c' read right after alpha1's jump, an error of
    about r1 (|alpha1'| h / 2)^(1/2) (core/command_filter.py), large where the finite-time term
    phi1 sig^gamma(v1) makes alpha1 steep.

    Asserted at 0.1 ms, the smallest step the suite can afford (two runs of 200,000 steps, side
    by side): proposed below case III. Its margin there is small; should a change of the
    floating-point order flip it by well under 1 %, check at 0.0125 ms before concluding."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context
    names = ('example2_proposed', 'example2_baseline_case3')
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context('spawn')) as pool:
        proposed, case3 = pool.map(_example2_steady_rms, names, (1e-4, 1e-4))
    assert proposed < case3, (proposed, case3)


def test_example2_known_gap_case3_beats_proposed_at_1_ms(run):
    """KNOWN GAP at the default h = 1 ms, asserted as measured: at the paper's r1 = r2 = 80,
    baseline case III (k1 = k2 = 100) has a lower steady RMS (~0.00186 rad) than the proposed
    controller (~0.00228), 1.22 times; in the step-size limit the order turns (previous test).

    The paper claims the proposed controller beats every baseline; the issue's monolithic
    explicit-Euler run gave 0.0014 against 0.009, 0.0036, 0.0023. What we found:
    - test_oracle.py: an independent monolithic loop with our discretisation agrees with ours
      to 1e-13 rad, so the figures are not a wiring error.
    - The issue's baseline figures are those of the other reading of (17), Gamma on the
      regressor term only (controller.leakage: identity; next test). With that law the proposed
      controller gets 0.009, so no single reading gives all four of the issue's figures.
    - The proposed figure moves with the discretisation, the baselines do not (within 5 %): a
      plain Euler loop gives 0.0030, a semi-implicit plant with x2c' read before alpha1's jump
      0.0013. As h -> 0 every variant tends to ~0.00176 (ours: 0.00228, 0.00206, 0.00188, 0.00187,
      0.00176 at h = 1, 0.5, 0.125, 0.05, 0.0125 ms) against case III's 0.00186-0.00189: a loss
      at 1 ms, a win by ~7 % in the continuous-time limit (previous test).
    - Reading x2c' before alpha1's jump (command_filter.x2c_dot_sample: held_input) gives
      0.00175, which beats case III (0.00193): see the test below for why it is not the default.
    - Most of the proposed error is 13-40 Hz bursts at the reference's velocity reversals, where
      the paper's filter (r = 80) lags the fast finite-time alpha1; with r1 = r2 = 200 the
      proposed controller wins clearly (test_example2_faster_filter_beats_case3).
    - The 1 ms excess comes with alpha1's finite-time term phi1 sig^gamma(v1), which is not
      Lipschitz at v1 = 0 and so is what a 1 ms sample resolves worst: with phi1 = 0 (phi2 =
      kappa1 = 50) the 1 ms and 0.1 ms runs agree (0.00260, 0.00263); with phi1 = 50 the 1 ms
      run is 16 % above the 0.1 ms one with phi2 = 0 (0.00244, 0.00210), 22 % with the paper's
      gains (0.00228, 0.00187) and 115 % with kappa1 = 0 (0.00202, 0.00094).
    If this test fails, the behaviour changed: either the gap closed at 1 ms (turn this into
    "proposed < case III") or something else moved the numbers.
    """
    proposed = steady_rms(run('example2_proposed'))
    case3 = steady_rms(run('example2_baseline_case3'))
    assert proposed > 1.1 * case3, (proposed, case3)   # a gap beyond the metric's spread
    assert proposed < 1.5 * case3, (proposed, case3)   # a gap, not a breakdown


@pytest.mark.parametrize('case, issue_figure', [(1, 0.009), (3, 0.0023)])
def test_example2_issue_baseline_figures_follow_the_identity_leakage(case, issue_figure):
    """The issue's Example 2 baseline figures (I 0.009, II 0.0036, III 0.0023 rad, from a
    monolithic explicit-Euler run) are reproduced by theta^' = -Gamma Y^T v2 - 2 rho theta^
    (measured: 0.0086, 0.00229), not by the default reading of (17) (0.00637, 0.00186)."""
    trajectory = simulate(config(f'example2_baseline_case{case}', controller__leakage='identity'))
    assert trajectory.stop_reason == ''
    assert abs(steady_rms(trajectory) / issue_figure - 1) < 0.1, steady_rms(trajectory)


@pytest.mark.parametrize('example', [1, 2])
def test_with_x2c_dot_before_the_jump_the_proposed_controller_beats_every_baseline(example):
    """command_filter.x2c_dot_sample: held_input (x2c' = l1 with alpha1_k-1). At h = 1 ms the two
    readings of x2c' bracket the h -> 0 limit from opposite sides, and neither is the closer in
    both examples (measured, steady RMS at h = 1, 0.25, 0.1 ms):
      Ex1 proposed  new_input 0.0195 0.0201 0.0204   held_input 0.0236 0.0224 0.0216
      Ex1 case III  new_input 0.0400 0.0443 0.0457   held_input 0.0562 0.0524 0.0509
      Ex2 proposed  new_input 0.00228 0.00178 0.00187  held_input 0.00175 0.00174 0.00175
      Ex2 case III  new_input 0.00186 0.00188 0.00189  held_input 0.00193 0.00191 0.00191
    (Ex2 proposed at 6.25 us: 0.00176 with either reading), so the default stays the literal
    reading of (15). With held_input the paper's ordering holds
    in Example 2 too (measured 0.00175 against 0.00667, 0.00289, 0.00193)."""
    sample = {'command_filter__x2c_dot_sample': 'held_input'}
    proposed = steady_rms(simulate(config(f'example{example}_proposed', **sample)))
    for case in (1, 2, 3):
        baseline = steady_rms(simulate(config(f'example{example}_baseline_case{case}', **sample)))
        assert proposed < baseline, (example, case, proposed, baseline)


def test_example2_faster_filter_beats_case3(run):
    """With r1 = r2 = 200 (not the paper's 80) the proposed controller beats baseline case III."""
    proposed = steady_rms(run('example2_proposed_r200'))
    case3 = steady_rms(run('example2_baseline_case3'))
    assert proposed < case3, (proposed, case3)
    assert proposed < 0.5 * steady_rms(run('example2_proposed'))


def test_example2_diverges_from_example1_start():
    """From Example 1's initial state, Example 2's gains drive alpha1 to ~180 rad/s; the loop
    diverges and the run ends at the step where the state leaves plant.state_bound (measured:
    after step 223, t = 0.224 s, 13 steps before it would turn non-finite), with a stop reason
    and only finite rows (but psi of the last row, never applied)."""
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


def test_step_size_convergence_example1(run):
    """Halving the control period with every substep count fixed halves every internal step
    (plant RK4, command filter, compensation); the steady RMS (5-10 s of a 10 s run) must change
    by a shrinking amount over h = 2, 1, 0.5, 0.25 ms.

    Measured: 0.01015, 0.01127, 0.01216, 0.01296 rad, differences 1.12e-3, 8.9e-4, 8.1e-4:
    shrinking, but slowly (~h^(1/2)). Over the full 5-20 s window of a 20 s run the changes are
    not monotone (-3.1e-4, -2e-7, +4.1e-4; see tools/convergence_study.py), so only the 10 s
    study the issue asks for is asserted.
    """
    rms = []
    for h in (0.002, 0.001, 0.0005, 0.00025):
        if h == 0.001:
            tr = run('example1_proposed')      # the 10 s run is the prefix of the 20 s one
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
