"""
Figures of merit of one run, as pure functions on a `Trajectory`.

They need nothing but the arrays, so they work alike on a recorded run (`analysis.run.load_run`)
and on the ROS-free closed loop (`blocks.simulate`).

Conventions:

* OTE(t) = ||q(t) - xd(t)|| (Euclidean, over the joints), rad -- the paper's output tracking error;
* the settling time is the time of the first sample after which OTE never leaves the band
  (OTE <= band from that sample to the end): 0 if OTE is inside the band throughout, inf if the
  last sample is still outside;
* the steady-state window is t >= start. A run that ends before `start` gets the window fitted
  to it, its second half (`fitted_start`): `steady_complete` is False and `steady_note` says so;
  only a run without samples has NaN steady figures;
* units: a joint's q is in rad (revolute) or m (prismatic, `joint_units`); OTE mixes them when
  the joints do, and `ote_unit` says so ('rad', 'm' or 'rad and m').
* torques: peak |.| and RMS per joint over the whole run, of tau (the controller's command,
  before the backlash) and psi (after it; NaN entries -- the last row of a recorded run -- are
  ignored).

`RunMetrics.to_dict()` is strict JSON: non-finite numbers become null (the `settled` and
`steady_complete` flags tell "never settled" and "too short" apart).
"""
from dataclasses import asdict, dataclass, field
import math

import numpy as np

DEFAULT_BAND = 0.1   # rad
DEFAULT_START = 5.0  # s


def ote(trajectory):
    """OTE(t) = ||q - xd|| per sample, rad."""
    return np.linalg.norm(np.asarray(trajectory['q']) - np.asarray(trajectory['xd']), axis=1)


def settling_time(t, error, band=DEFAULT_BAND):
    """
    Return the first sample time after which `error` stays <= band.

    Return 0 if `error` is inside the band throughout, inf if its last sample is outside.
    NaN counts as outside the band.
    """
    t, error = np.asarray(t, dtype=float), np.asarray(error, dtype=float)
    if len(t) == 0:
        return math.inf
    outside = np.flatnonzero(~(error <= band))
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    return math.inf if last + 1 >= len(t) else float(t[last + 1])


def fitted_start(t, start=DEFAULT_START):
    """Return `start`, or half the run's end time for a run that ends before it."""
    end = float(t[-1]) if len(t) else math.nan
    return start if not len(t) or end >= start else end / 2


def ote_unit(units):
    """Return the unit of OTE over joints of `units`: 'rad', 'm', or 'rad and m' (mixed)."""
    kinds = sorted(set(units) or {'rad'}, reverse=True)
    return ' and '.join(kinds)


def steady_window(t, start=DEFAULT_START):
    """Return the boolean mask of the samples with t >= start."""
    return np.asarray(t, dtype=float) >= start


def rms(x, axis=None):
    """Return the root mean square over all entries, or along `axis`, of a non-empty array."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.mean(x ** 2, axis=axis))


def nan_peak_rms(x):
    """Return (peak |x|, RMS x) per column, ignoring NaN; NaN for a column with no finite entry."""
    x = np.asarray(x, dtype=float)
    peak, root = np.full(x.shape[1], np.nan), np.full(x.shape[1], np.nan)
    for j in range(x.shape[1]):
        column = x[:, j][~np.isnan(x[:, j])]
        if column.size:
            peak[j] = np.max(np.abs(column))
            root[j] = np.sqrt(np.mean(column ** 2))
    return peak, root


@dataclass
class RunMetrics:
    """The figures of merit of one run (see the module docstring for their definitions)."""

    name: str
    steps: int
    end_time: float                 # t of the last sample, s
    band: float                     # rad
    start: float                    # s, start of the steady-state window
    settling_time: float            # s; inf if never settled
    settled: bool
    steady_complete: bool           # False: the run ends before `start`
    steady_note: str
    steady_rms: float               # rad, RMS OTE over t >= start
    steady_max: float               # rad, max OTE over t >= start
    max_ote: float                  # rad, over the whole run
    final_ote: float                # rad
    joint_names: list
    joint_rms: list                 # rad (or m), RMS of q_j - xd_j over t >= start
    tau_peak: list                  # N m, per joint
    tau_rms: list
    psi_peak: list
    psi_rms: list
    parameter_names: list
    theta_hat_final: dict           # name -> value
    # wall_time_s, steps_per_second, real_time_factor, ...
    wall: dict = field(default_factory=dict)
    stop_reason: str = ''
    model: str = ''
    engine: str = ''  # the plant's engine: model, or mujoco and its integrator
    start_time: float = 0.0         # t of the first sample, s
    gaps: list = field(default_factory=list)  # [t first, t last, steps] of each missing run
    partial: str = ''               # why the samples are part of the run only, or ''
    joint_units: list = field(default_factory=list)  # 'rad' or 'm' per joint; empty: all rad

    @property
    def ote_unit(self):
        """Return the unit of OTE: 'rad', 'm', or 'rad and m' for a run that mixes them."""
        return ote_unit(self.joint_units)

    @property
    def peak_tau(self):
        """Return the largest peak |tau| over the joints, N m."""
        return float(np.nanmax(self.tau_peak)) if len(self.tau_peak) else math.nan

    @property
    def peak_psi(self):
        """Return the largest peak |psi| over the joints, N m (NaN entries ignored)."""
        values = [v for v in self.psi_peak if not math.isnan(v)]
        return max(values) if values else math.nan

    def to_dict(self):
        """Return the metrics as strict JSON: non-finite numbers become None."""
        out = asdict(self)
        out['peak_tau'] = self.peak_tau
        out['peak_psi'] = self.peak_psi
        return _json_safe(out)


def _json_safe(value):
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def gaps(t, period):
    """
    Return [t first, t last, count] of each run of steps missing from samples `t`.

    A run starts at step 0 (t = 0): samples that start later miss their first steps too.
    """
    steps = np.rint(np.asarray(t, dtype=float) / period).astype(np.int64)
    steps = np.concatenate([[-1], steps])
    jumps = np.flatnonzero(np.diff(steps) > 1)
    return [[float((steps[i] + 1) * period), float((steps[i + 1] - 1) * period),
             int(steps[i + 1] - steps[i] - 1)] for i in jumps]


def run_metrics(trajectory, *, band=DEFAULT_BAND, start=DEFAULT_START, name='', joint_names=None,
                parameter_names=None, run_info=None, model='', joint_units=None,
                period=None, engine=''):
    """
    Compute every figure of merit of one run.

    `run_info` is analysis.run.run_info's dict (or None). With `period` (the control period, s)
    the steps missing between samples are listed (`gaps`); the figures are of the samples.
    """
    t = np.asarray(trajectory.t, dtype=float)
    q, xd = np.asarray(trajectory['q']), np.asarray(trajectory['xd'])
    n = q.shape[1]
    theta_hat = np.asarray(trajectory['theta_hat'])
    joint_names = (list(joint_names) if joint_names is not None
                   else [f'joint{j + 1}' for j in range(n)])
    parameter_names = (list(parameter_names) if parameter_names is not None
                       else [f'theta{i + 1}' for i in range(theta_hat.shape[1])])
    error = ote(trajectory)
    settle = settling_time(t, error, band)
    asked, start = start, fitted_start(t, start)
    window = steady_window(t, start)
    complete = start == asked and bool(window.any())
    note = ''
    if window.any():
        steady_rms, steady_max = float(rms(error[window])), float(np.max(error[window]))
        joint_rms = rms((q - xd)[window], axis=0).tolist()
    else:
        steady_rms = steady_max = math.nan
        joint_rms = [math.nan] * n
    if not complete:
        end = f'{t[-1]:.6g} s' if len(t) else 'its start (no samples)'
        note = f'run ends at t = {end}, before the steady-state window t >= {asked:g} s'
        if window.any():
            note += f': the steady figures are over its second half, t >= {start:g} s'
    tau_peak, tau_rms = nan_peak_rms(trajectory['tau'])
    psi_peak, psi_rms = nan_peak_rms(trajectory['psi'])
    final_theta = theta_hat[-1] if len(theta_hat) else np.full(len(parameter_names), np.nan)
    wall = {}
    if run_info:
        keys = ('wall_time_s', 'steps', 'steps_per_second', 'executor', 'fault', 'rejected',
                'kept_apart')
        wall = {k: run_info[k] for k in keys if k in run_info}
        wall_time = run_info.get('wall_time_s')
        if wall_time and len(t) > 1:
            dt = float(np.median(np.diff(t)))
            wall['real_time_factor'] = round(len(t) * dt / wall_time, 3)
    return RunMetrics(
        name=name, steps=len(t), end_time=float(t[-1]) if len(t) else math.nan, band=float(band),
        start=float(start), settling_time=settle, settled=math.isfinite(settle),
        steady_complete=complete, steady_note=note, steady_rms=steady_rms, steady_max=steady_max,
        max_ote=float(np.max(error)) if len(error) else math.nan,
        final_ote=float(error[-1]) if len(error) else math.nan,
        joint_names=joint_names, joint_rms=list(joint_rms), tau_peak=tau_peak.tolist(),
        tau_rms=tau_rms.tolist(), psi_peak=psi_peak.tolist(), psi_rms=psi_rms.tolist(),
        parameter_names=parameter_names,
        theta_hat_final={k: float(v) for k, v in zip(parameter_names, final_theta)},
        wall=wall, stop_reason=getattr(trajectory, 'stop_reason', '') or '', model=model,
        engine=engine, joint_units=list(joint_units or ()),
        start_time=float(t[0]) if len(t) else math.nan,
        gaps=gaps(t, period) if period and len(t) else [])
