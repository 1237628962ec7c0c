"""
PNG figures of runs, laid out like the paper's (Meng, Zhao and Yu 2019, Section 4).

* `tracking`  -- q against xd per joint (Figs 1 and 8);
* `theta_hat` -- the parameter estimates (Fig 2), with the true values dashed when given;
* `filter`    -- the virtual control alpha1 against the filtered x2c per joint (Fig 3);
* `ote`       -- OTE on a log scale, with the settling band and the steady-state window;
* `torque`    -- tau (before the backlash) and psi (after it) per joint;
* `ote_compare` -- OTE curves of several runs overlaid, log scale (Figs 7 and 9).

Figures are drawn on `matplotlib.figure.Figure` with the Agg canvas, never through pyplot, so
no display is needed and nothing is left in pyplot's global state. Long series are decimated
to a min/max envelope per bucket, which keeps the peaks (and the chattering band) visible.
"""
from pathlib import Path

from arm_ftc.analysis.metrics import DEFAULT_BAND, DEFAULT_START, ote, ote_unit
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

DPI = 110
MAX_POINTS = 4000  # per curve, after decimation
RUN_FIGURES = ('tracking', 'theta_hat', 'filter', 'ote', 'torque')


def decimate(t, y, max_points=MAX_POINTS):
    """
    Reduce (t, y) to about max_points samples: the first, min and max of each bucket.

    y may be 1-D or (samples, columns); columns are reduced together (the union of their
    extreme samples), so they stay aligned with t.
    """
    t, y = np.asarray(t), np.asarray(y)
    count = len(t)
    if count <= max_points:
        return t, y
    buckets = max(1, max_points // 3)
    size = int(np.ceil(count / buckets))
    cut = (count // size) * size
    y2 = y.reshape(count, -1)
    keep = [np.arange(0, cut, size)]
    for column in y2.T:
        block = np.nan_to_num(column[:cut], nan=0.0).reshape(-1, size)
        base = np.arange(0, cut, size)
        keep += [base + block.argmin(axis=1), base + block.argmax(axis=1)]
    keep.append(np.arange(cut, count))
    index = np.unique(np.concatenate(keep))
    return t[index], y[index]


def _figure(rows, height=2.1, width=7.0):
    figure = Figure(figsize=(width, 0.9 + height * rows), dpi=DPI)
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return figure, axes


def _save(figure, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    return path


def _joint_names(trajectory, joint_names):
    n = trajectory['q'].shape[1]
    return list(joint_names) if joint_names is not None else [f'joint{j + 1}' for j in range(n)]


def _title(kind, name):
    return f'{kind} -- {name}' if name else kind


def _joint_pairs_figure(trajectory, path, signals, unit, title, *, name='', joint_names=None,
                        joint_units=None):
    """
    Draw one panel per joint with two signals.

    `signals` is ((key, style, TeX label), (key, style, TeX label)); `unit` is the revolute
    joints', and 'rad' in it becomes 'm' for a prismatic joint of `joint_units`.
    """
    names = _joint_names(trajectory, joint_names)
    units = list(joint_units or ()) + ['rad'] * len(names)
    figure, axes = _figure(len(names))
    for j, (ax, joint) in enumerate(zip(axes, names)):
        joint_unit = unit.replace('rad', 'm') if units[j] == 'm' else unit
        columns = np.column_stack([trajectory[key][:, j] for key, _, _ in signals])
        t, y = decimate(trajectory.t, columns)
        for i, (_, style, label) in enumerate(signals):
            width = 1.1 if style.endswith('--') else 1.0
            ax.plot(t, y[:, i], style, lw=width, label=f'{label} ({joint})')
        ax.set_ylabel(f'{joint} ({joint_unit})')
        ax.legend(loc='upper right', fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('t (s)')
    axes[0].set_title(_title(title, name))
    return _save(figure, path)


def tracking_figure(trajectory, path, *, name='', joint_names=None, joint_units=None):
    """Plot q_j and xd_j against t, one panel per joint (Figs 1 and 8)."""
    signals = (('xd', 'k--', '$x_d$'), ('q', 'C0', '$q$'))
    return _joint_pairs_figure(trajectory, path, signals, 'rad',
                               'Joint position q and reference $x_d$',
                               name=name, joint_names=joint_names, joint_units=joint_units)


def theta_hat_figure(trajectory, path, *, name='', parameter_names=None, theta_true=None):
    """Plot the estimates theta^_i against t (Fig 2), true values dashed in the same colour."""
    theta_hat = trajectory['theta_hat']
    names = (list(parameter_names) if parameter_names is not None
             else [f'theta{i + 1}' for i in range(theta_hat.shape[1])])
    figure, axes = _figure(1, height=3.2)
    ax = axes[0]
    t, y = decimate(trajectory.t, theta_hat)
    for i, label in enumerate(names):
        ax.plot(t, y[:, i], color=f'C{i % 10}', lw=1.1, label=f'$\\hat\\theta$ {label}')
        if theta_true is not None:
            ax.axhline(theta_true[i], color=f'C{i % 10}', ls='--', lw=0.8)
    ax.set_xlabel('t (s)')
    ax.set_ylabel('estimate (model units)')
    suffix = '; dashed: true values' if theta_true is not None else ''
    ax.set_title(_title('Parameter estimates $\\hat\\theta$' + suffix, name), fontsize=10)
    ax.legend(loc='best', fontsize=7, ncol=2 if len(names) > 4 else 1)
    ax.grid(alpha=0.3)
    return _save(figure, path)


def filter_figure(trajectory, path, *, name='', joint_names=None):
    """Plot alpha1_j (filter input) against x2c_j (filter output) per joint (Fig 3)."""
    signals = (('alpha1', 'C1', '$\\alpha_1$'), ('x2c', 'C0--', '$x_{2c}$'))
    return _joint_pairs_figure(trajectory, path, signals, 'rad/s',
                               'Virtual control $\\alpha_1$ and command-filter output $x_{2c}$',
                               name=name, joint_names=joint_names)


def _positive(y):
    y = np.asarray(y, dtype=float)
    # On a log axis a zero OTE (a start at the reference) cannot be drawn: leave a gap.
    return np.where(y > 0, y, np.nan)


def ote_figure(trajectory, path, *, name='', band=DEFAULT_BAND, start=DEFAULT_START,
               unit='rad'):
    """Plot OTE against t on a log scale, with the settling band and the steady window's start."""
    figure, axes = _figure(1, height=3.0)
    ax = axes[0]
    t, y = decimate(trajectory.t, ote(trajectory))
    ax.semilogy(t, _positive(y), 'C0', lw=1.0, label='OTE = $\\|q - x_d\\|$')
    ax.axhline(band, color='C3', ls=':', lw=1.0, label=f'band {band:g} {unit}')
    if len(trajectory.t) and trajectory.t[-1] >= start:
        ax.axvline(start, color='0.4', ls='--', lw=0.8, label=f'steady window t >= {start:g} s')
    ax.set_xlabel('t (s)')
    ax.set_ylabel(f'OTE ({unit})')
    ax.set_title(_title('Output tracking error', name))
    ax.legend(loc='upper right', fontsize=8)
    ax.grid(alpha=0.3, which='both')
    return _save(figure, path)


def torque_figure(trajectory, path, *, name='', joint_names=None):
    """Plot tau_j (controller command) and psi_j (after the backlash) per joint."""
    names = _joint_names(trajectory, joint_names)
    figure, axes = _figure(len(names))
    for j, (ax, joint) in enumerate(zip(axes, names)):
        columns = np.column_stack([trajectory['tau'][:, j], trajectory['psi'][:, j]])
        t, y = decimate(trajectory.t, columns)
        ax.plot(t, y[:, 0], 'C0', lw=0.9, label=f'$\\tau$ ({joint}, before backlash)')
        ax.plot(t, y[:, 1], 'C3', lw=0.9, alpha=0.8, label=f'$\\psi$ ({joint}, after backlash)')
        ax.set_ylabel(f'{joint} (N m)')
        ax.legend(loc='upper right', fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('t (s)')
    axes[0].set_title(_title('Control torque $\\tau$ and actuator output $\\psi$', name))
    return _save(figure, path)


def run_figures(trajectory, out, *, name='', joint_names=None, parameter_names=None,
                theta_true=None, band=DEFAULT_BAND, start=DEFAULT_START, joint_units=None):
    """Draw every per-run figure into directory `out`; return {kind: path}."""
    out = Path(out)
    joints = {'name': name, 'joint_names': joint_names}
    return {
        'tracking': tracking_figure(trajectory, out / 'tracking.png', joint_units=joint_units,
                                    **joints),
        'theta_hat': theta_hat_figure(trajectory, out / 'theta_hat.png', name=name,
                                      parameter_names=parameter_names, theta_true=theta_true),
        'filter': filter_figure(trajectory, out / 'filter.png', **joints),
        'ote': ote_figure(trajectory, out / 'ote.png', name=name, band=band, start=start,
                          unit=ote_unit(joint_units or ())),
        'torque': torque_figure(trajectory, out / 'torque.png', **joints),
    }


def compare_figure(runs, path, *, title='Output tracking error', band=DEFAULT_BAND):
    """
    Overlay the OTE curves of several runs on a log scale (Figs 7 and 9).

    `runs` is [(label, trajectory)].
    """
    figure, axes = _figure(1, height=3.4)
    ax = axes[0]
    styles = ('-', '--', '-.', ':')
    for i, (label, trajectory) in enumerate(runs):
        t, y = decimate(trajectory.t, ote(trajectory))
        ax.semilogy(t, _positive(y), color=f'C{i % 10}',
                    ls=styles[i % len(styles)], lw=1.0, label=label)
    ax.axhline(band, color='0.5', ls=':', lw=0.8, label=f'band {band:g} rad')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('OTE = $\\|q - x_d\\|$ (rad)')
    ax.set_title(title)
    ax.legend(loc='upper right', fontsize=8)
    ax.grid(alpha=0.3, which='both')
    return _save(figure, path)
