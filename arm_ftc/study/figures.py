"""
Figures of merit without trajectories, and what a Monte Carlo report draws from the rows.

`Figures` accumulates the figures of merit of many runs row by row (the batch engine steps
hundreds of runs at once and keeps none of their trajectories), with the definitions of
`analysis.metrics.run_metrics` on what a graph's bag holds, and each run's mean OTE in BINS
equal time bins (`ote_bins` makes the same bins from a recorded trajectory, for the graph
engines). From the rows, `statistics` gives the summary statistics per controller and `bands`
the OTE percentiles per time bin over the runs, for the report.

Memory: both take the rows one at a time (a study's rows are read back from its folder, see
`table.Rows`). The statistics keep one float per ok run and metric, exact percentiles needing
them all; the bands' bin means go to a temporary file and are taken from it a few bins at a
time, so a study holds a fixed size of them whatever its number of runs.
"""
from array import array
import math
import tempfile

from arm_ftc.analysis.metrics import fitted_start, rms, RunMetrics, steady_window
import numpy as np

CHUNK = 200           # rows buffered between updates of the figures
BINS = 100            # time bins of the per-run OTE summary (the percentile bands)
PERCENTILES = (5, 25, 50, 75, 95)
# (metric, label) summarised per controller in a Monte Carlo report
SUMMARISED = (('steady_rms', 'steady RMS OTE (rad)'), ('steady_max', 'max OTE t >= start (rad)'),
              ('max_ote', 'max OTE (rad)'), ('settling_time', 'settling time (s)'),
              ('peak_tau', 'peak |tau| (N m)'))


class Figures:
    """
    The figures of merit of a batch's runs, accumulated row by row; no trajectory is kept.

    Step by step, `row(k, ...)` takes row k of every run still in the batch (buffered, CHUNK
    rows at a time, after `start_buffer`); `rows(k0, q, xd, tau, theta_hat)` takes rows k0 ..
    k0 + K - 1 at once as (runs, K, n) arrays (theta_hat: (runs, p), the last row's) and `psi`
    the psi of the rows a graph's bag holds it for. `take` drops runs, `metrics` gives one
    run's RunMetrics. Definitions: `analysis.metrics`.
    """

    def __init__(self, size, n, p, steps, period_ns, band, start, bins=BINS):
        self.steps, self.period_ns, self.band, self.start = steps, period_ns, band, start
        self.bins = max(1, min(bins, steps))
        self.arrays = {
            'rows': np.zeros(size, dtype=int), 'last_outside': np.full(size, -1),
            'steady_sq': np.zeros(size), 'steady_count': np.zeros(size, dtype=int),
            'steady_max': np.full(size, -math.inf), 'max_ote': np.full(size, -math.inf),
            'final_ote': np.full(size, math.nan), 'joint_sq': np.zeros((size, n)),
            'theta_hat': np.full((size, p), math.nan),
            'bin_sum': np.zeros((size, self.bins)), 'bin_count': np.zeros(self.bins, dtype=int),
        }
        # The rows before `start`: a run that ends before it has its steady figures over its
        # second half (analysis.metrics.fitted_start), which only its end decides.
        self.before_start = int(np.count_nonzero(np.arange(steps) * period_ns / 1e9 < start))
        self.arrays['early_error'] = np.empty((size, self.before_start, n))
        for signal in ('tau', 'psi'):
            self.arrays[f'{signal}_peak'] = np.full((size, n), math.nan)
            self.arrays[f'{signal}_sq'] = np.zeros((size, n))
            self.arrays[f'{signal}_count'] = np.zeros((size, n), dtype=int)

    def __getitem__(self, name):
        return self.arrays[name]

    # Step by step: rows are buffered and taken CHUNK at a time, numpy's cost per call being
    # far above its cost per element at a batch's sizes.
    def start_buffer(self, n, chunk=CHUNK):
        """Buffer `chunk` rows of n joints between `row` calls and the figures."""
        size = len(self.arrays['rows'])
        self.buffer = {name: np.empty((size, chunk, n)) for name in ('q', 'xd', 'tau', 'psi')}
        self.filled, self.k0, self.last_theta, self.psi_filled = 0, 0, None, 0

    def row(self, k, q, xd, tau, theta_hat, psi_before=None):
        """
        Take row k of every run in the batch: q, xd, tau (runs, n), theta^ (runs, p).

        `psi_before` is psi of row k - 1, the torque that drove the arm from q_k-1 to q_k: a
        graph's bag holds a row's psi only with the state of the next step, so a run's last
        row never has one.
        """
        if psi_before is not None:
            if self.psi_filled == self.buffer['psi'].shape[1]:
                self._flush_psi()
            self.buffer['psi'][:, self.psi_filled] = psi_before
            self.psi_filled += 1
        if self.filled == self.buffer['q'].shape[1]:
            self._flush_rows()
        if not self.filled:
            self.k0 = k
        for name, value in (('q', q), ('xd', xd), ('tau', tau)):
            self.buffer[name][:, self.filled] = value
        self.last_theta = theta_hat
        self.filled += 1

    def flush(self):
        """Take the buffered rows into the figures."""
        if getattr(self, 'buffer', None) is not None:
            self._flush_rows()
            self._flush_psi()

    def _flush_rows(self):
        f, b = self.filled, self.buffer
        if f:
            self.rows(self.k0, b['q'][:, :f], b['xd'][:, :f], b['tau'][:, :f], self.last_theta)
        self.filled = 0

    def _flush_psi(self):
        if self.psi_filled:
            self.psi(self.buffer['psi'][:, :self.psi_filled])
        self.psi_filled = 0

    def rows(self, k0, q, xd, tau, theta_hat):
        """Take rows k0 .. k0 + K - 1: q, xd, tau (runs, K, n), theta^ of the last (runs, p)."""
        a = self.arrays
        count = q.shape[1]
        error = q - xd
        ote = np.linalg.norm(error, axis=-1)                      # (runs, K)
        a['rows'] += count
        early = max(0, min(count, self.before_start - k0))
        if early:
            a['early_error'][:, k0:k0 + early] = error[:, :early]
        outside = ~(ote <= self.band)
        last = k0 + count - 1 - np.argmax(outside[:, ::-1], axis=1)
        a['last_outside'] = np.where(outside.any(axis=1), last, a['last_outside'])
        t = np.arange(k0, k0 + count) * self.period_ns / 1e9
        window = t >= self.start
        if window.any():
            steady = ote[:, window]
            a['steady_sq'] += (steady ** 2).sum(axis=1)
            a['steady_count'] += int(window.sum())
            a['steady_max'] = np.maximum(a['steady_max'], steady.max(axis=1))
            a['joint_sq'] += (error[:, window] ** 2).sum(axis=1)
        a['max_ote'] = np.maximum(a['max_ote'], ote.max(axis=1))
        a['final_ote'] = ote[:, -1]
        a['theta_hat'] = theta_hat
        self._peak('tau', tau)
        where = np.arange(k0, k0 + count) * self.bins // self.steps
        for b in np.unique(where):
            a['bin_sum'][:, b] += ote[:, where == b].sum(axis=1)
            a['bin_count'][b] += int((where == b).sum())

    def psi(self, psi):
        """Take the psi of rows a graph's bag holds it for, an array of (runs, K, n)."""
        self._peak('psi', psi)

    def _peak(self, signal, x):
        a = self.arrays
        a[f'{signal}_peak'] = np.fmax(a[f'{signal}_peak'], np.fmax.reduce(np.abs(x), axis=1))
        finite = ~np.isnan(x)
        a[f'{signal}_sq'] += (np.where(finite, x, 0.0) ** 2).sum(axis=1)
        a[f'{signal}_count'] += finite.sum(axis=1)

    def take(self, keep):
        """Keep the runs `keep` (a boolean mask)."""
        self.flush()
        for name, value in self.arrays.items():
            if name != 'bin_count':
                self.arrays[name] = value[keep]
        for name, value in getattr(self, 'buffer', {}).items():
            self.buffer[name] = value[keep]

    def metrics(self, i, *, name, joint_names, parameter_names, model, stop_reason=''):
        """Return run i's RunMetrics (the rows it got so far) and its OTE bin means."""
        self.flush()
        a = self.arrays
        steps = int(a['rows'][i])
        t_of = lambda k: k * self.period_ns / 1e9  # noqa: E731
        last = int(a['last_outside'][i])
        if last < 0:
            settle = 0.0
        else:
            settle = math.inf if last + 1 >= steps else t_of(last + 1)
        count = int(a['steady_count'][i])
        n = len(joint_names)
        end_time = t_of(steps - 1) if steps else math.nan
        if steps and end_time < self.start:  # the window fitted to the run: its second half
            fitted = fitted_start(np.arange(steps) * self.period_ns / 1e9, self.start)
            error = a['early_error'][i, :steps]
            window = steady_window(np.arange(steps) * self.period_ns / 1e9, fitted)
            ote = np.linalg.norm(error, axis=-1)
            steady_rms, steady_max = float(rms(ote[window])), float(np.max(ote[window]))
            joint_rms = rms(error[window], axis=0).tolist()
            note = (f'run ends at t = {end_time:.6g} s, before the steady-state window t >= '
                    f'{self.start:g} s: the steady figures are over its second half, t >= '
                    f'{fitted:g} s')
        elif count:
            steady_rms = math.sqrt(a['steady_sq'][i] / count)
            steady_max = float(a['steady_max'][i])
            joint_rms = np.sqrt(a['joint_sq'][i] / count).tolist()
            note = ''
        else:
            steady_rms = steady_max = math.nan
            joint_rms = [math.nan] * n
            end = f'{t_of(steps - 1):.6g} s' if steps else 'its start (no samples)'
            note = f'run ends at t = {end}, before the steady-state window t >= {self.start:g} s'

        def peak_rms(signal):
            counts = a[f'{signal}_count'][i]
            with np.errstate(invalid='ignore', divide='ignore'):
                root = np.where(counts > 0, np.sqrt(a[f'{signal}_sq'][i] / counts), math.nan)
            return a[f'{signal}_peak'][i].tolist(), root.tolist()
        tau_peak, tau_rms = peak_rms('tau')
        psi_peak, psi_rms = peak_rms('psi')
        metrics = RunMetrics(
            name=name, steps=steps, end_time=t_of(steps - 1) if steps else math.nan,
            band=float(self.band), start=float(self.start), settling_time=settle,
            settled=math.isfinite(settle), steady_complete=bool(count), steady_note=note,
            steady_rms=steady_rms, steady_max=steady_max,
            max_ote=float(a['max_ote'][i]) if steps else math.nan,
            final_ote=float(a['final_ote'][i]), joint_names=list(joint_names),
            joint_rms=joint_rms, tau_peak=tau_peak, tau_rms=tau_rms, psi_peak=psi_peak,
            psi_rms=psi_rms, parameter_names=list(parameter_names),
            theta_hat_final={k: float(v) for k, v in zip(parameter_names, a['theta_hat'][i])},
            stop_reason=stop_reason, model=model)
        with np.errstate(invalid='ignore', divide='ignore'):
            bins = a['bin_sum'][i] / self.arrays['bin_count']
        if steps < self.steps:
            bins = np.full(self.bins, math.nan)  # a run that stopped early has no bands
        return metrics, bins


def ote_bins(trajectory, steps, bins=BINS):
    """Return the mean OTE of a recorded run in `bins` time bins of its `steps` (NaN if short)."""
    q, xd = np.asarray(trajectory['q']), np.asarray(trajectory['xd'])
    figures = Figures(1, q.shape[1], 1, steps, 1, 0.0, math.inf, bins)
    if len(q) != steps:
        return np.full(figures.bins, math.nan)
    figures.rows(0, q[None], xd[None], np.zeros_like(q)[None], np.zeros((1, 1)))
    return figures['bin_sum'][0] / figures['bin_count']


def statistics(rows, controllers, metrics=SUMMARISED):
    """
    Return {controller: {metric: {...}}}: the summary statistics of the ok runs' metrics.

    Per metric: runs (ok runs with a finite value), mean, std (over the runs, ddof 0) and the
    PERCENTILES (numpy's linear interpolation), over the finite values; a settling time is
    infinite for a run that never settled, so `never` counts those and the statistics are over
    the runs that settled. NaN where no run has a finite value. One pass over `rows`.
    """
    values = {c: {metric: array('d') for metric, _ in metrics} for c in controllers}
    ok_runs = dict.fromkeys(controllers, 0)
    for row in rows:
        if row['status'] != 'ok' or row['controller'] not in values:
            continue
        ok_runs[row['controller']] += 1
        for metric, kept in values[row['controller']].items():
            kept.append(_number(row['metrics'].get(metric)))
    out = {}
    for controller in controllers:
        out[controller] = {}
        for metric, _ in metrics:
            every = np.frombuffer(values[controller][metric], dtype=float)
            finite = every[np.isfinite(every)]
            entry = {'ok_runs': ok_runs[controller], 'runs': int(finite.size),
                     'never': int(np.isinf(every).sum())}
            if finite.size:
                entry.update(mean=float(np.mean(finite)), std=float(np.std(finite)))
                entry.update({f'p{q}': float(v) for q, v in
                              zip(PERCENTILES, np.percentile(finite, PERCENTILES))})
            else:
                entry.update(mean=math.nan, std=math.nan, **{f'p{q}': math.nan
                                                             for q in PERCENTILES})
            out[controller][metric] = entry
    return out


def _number(value):
    if value is None:  # a stored row's JSON null: a non-finite figure
        return math.nan
    return float(value)


BAND_CHUNK = 8  # bins whose percentiles are taken at once (a column of each run's bins each)


def bands(rows, controller):
    """
    Return (runs, {percentile: per-bin values}) of the OTE bin means of `controller`'s ok runs.

    Only runs with every bin (a full-length ok run) count; the percentiles are numpy's over the
    runs, bin by bin. (0, {}) when no run has its bins. One pass over `rows`: the bins go to a
    temporary file, then BAND_CHUNK bins of every run at a time to numpy.
    """
    size, runs = None, 0
    with tempfile.TemporaryFile() as spool:
        for row in rows:
            if row['controller'] != controller or row['status'] != 'ok':
                continue
            bins = row.get('ote_bins')
            if bins is None or not len(bins):
                continue
            bins = np.asarray(bins, dtype=float)
            if not np.all(np.isfinite(bins)):
                continue
            if size is not None and bins.size != size:
                return 0, {}
            size = bins.size
            spool.write(bins.tobytes())
            runs += 1
        if not runs:
            return 0, {}
        spool.flush()
        stacked = np.memmap(spool, dtype=float, mode='r', shape=(runs, size))
        values = np.empty((len(PERCENTILES), size))
        for b in range(0, size, BAND_CHUNK):
            columns = np.array(stacked[:, b:b + BAND_CHUNK])
            values[:, b:b + BAND_CHUNK] = np.percentile(columns, PERCENTILES, axis=0)
        del stacked
    return runs, dict(zip(PERCENTILES, values))
