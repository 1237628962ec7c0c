"""
One run of a study, wherever an engine puts it.

`run_task(task)` is what the engines execute (in a process-pool worker or on a Dask worker). It
starts a fresh Python process for the run (`python -m arm_ftc.study.execute TASK RESULT`), which
calls `runner.run_graph` -- the same isolated lockstep node graph as `arm-ftc sim` -- records a
bag, computes the metrics of `arm_ftc.analysis.metrics` from it and writes them as JSON. One
process per run, whatever the engine, because:

* a graph is isolated from other processes (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF), not from other
  graphs in its own process: a Dask worker running several tasks in threads would mix them;
* a run that hangs past the study's timeout is killed, and one that crashes the interpreter
  (a segfault in a middleware library) is a row with its exit code, not a dead worker;
* every run starts from the same fresh state, so the table cannot depend on which runs a
  worker happened to execute before.

`run_task` never raises for a run's failure: it returns a result whose `status` is ok, fault
(RunResult.fault: the plant's state or the torque left its bound, a peer went silent), timeout,
error (an exception or a crashed process, with its reason) or interrupted (the run was stopped
by a signal; the study does not keep it and redoes it on resume).
"""
import json
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

STDERR_TAIL = 2000  # characters of a failed run's stderr kept for its reason
GRACE = 5.0         # s a run is given to stop after SIGTERM before it is killed


def one_line(text, limit=400):
    text = ' '.join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _package_root():
    import arm_ftc
    return str(Path(arm_ftc.__file__).resolve().parents[1])


def _child_environment(folder):
    env = dict(os.environ)
    # The child must import the same arm_ftc as this worker, installed or from a checkout.
    rest = os.pathsep + env['PYTHONPATH'] if env.get('PYTHONPATH') else ''
    env['PYTHONPATH'] = _package_root() + rest
    env['ROS_LOG_DIR'] = str(folder / 'ros_log')  # ROS's log files go away with the run's folder
    env.setdefault('PYTHONHASHSEED', '0')
    return env


def run_task(task):
    """
    Run one study run in a child process; return its result dict (see the module docstring).

    `task`: index, key, params_yaml, band, start, timeout (s or None), bag (a directory to keep
    the bag in, or None to record into a temporary folder and delete it), name.
    """
    started = time.perf_counter()
    folder = Path(tempfile.mkdtemp(prefix=f"arm_ftc_run{task['index']}_"))
    result = {'index': task['index'], 'key': task['key']}
    try:
        # the run's process dies with this one (die_with_parent), which it knows by its id
        (folder / 'task.json').write_text(json.dumps(dict(task, supervisor=os.getpid())))
        out_path, err_path = folder / 'result.json', folder / 'stderr.log'
        command = [sys.executable, '-m', 'arm_ftc.study.execute',
                   str(folder / 'task.json'), str(out_path)]
        with open(err_path, 'wb') as err:
            child = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=err, stderr=err,
                                     env=_child_environment(folder), cwd=str(folder))
            _RUNNING.append((child, folder))
            try:
                child.wait(timeout=task.get('timeout'))
                timed_out = False
            except subprocess.TimeoutExpired:
                timed_out = True
            finally:
                _stop(child)
                _RUNNING.remove((child, folder))
        if timed_out:
            result.update(status='timeout',
                          reason=f"no result within the timeout of {task['timeout']:g} s "
                                 'wall time; the run was killed')
        elif out_path.exists():
            result.update(json.loads(out_path.read_text()))
        elif child.returncode in (128 + signal.SIGINT, 128 + signal.SIGTERM):
            # a signal ended it with a callback stuck (spinning.ExecutorStuck): no result
            result.update(status='interrupted', reason='stopped by a signal before its result')
        else:
            tail = err_path.read_text(errors='replace')[-STDERR_TAIL:].strip().splitlines()
            last = next((line for line in reversed(tail) if line.strip()), '')
            reason = f"the run's process exited with status {child.returncode}"
            result.update(status='error',
                          reason=one_line(reason + (f': {last}' if last else '')))
    except Exception as error:  # the supervisor itself failed (no temp space, ...): still a row
        result.update(status='error', reason=one_line(f'{type(error).__name__}: {error}'))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    timing = result.setdefault('timing', {})
    timing.update(total_wall_s=round(time.perf_counter() - started, 3), host=socket.gethostname())
    result.setdefault('reason', '')
    result.setdefault('metrics', {})
    return result


def _stop(child):
    """
    Make sure the run's process is gone: SIGTERM, then SIGKILL after GRACE seconds.

    SIGTERM first, so that the runner stops the graph and closes its bag.
    """
    if child.poll() is not None:
        return
    child.terminate()
    try:
        child.wait(timeout=GRACE)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def _stop_pid(pid):
    """
    Do what _stop does, from a signal handler: with os calls, not the Popen's.

    The handler may interrupt run_task inside Popen.wait(), which holds the Popen's lock while
    it waits: Popen.wait() here would then wait for that lock for ever.
    """
    try:
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + GRACE
        while time.monotonic() < deadline:
            if os.waitpid(pid, os.WNOHANG)[0]:
                return
            time.sleep(0.05)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass  # gone already


_RUNNING = []  # (process, folder) of the runs this worker supervises (one, in a process pool)
PR_SET_PDEATHSIG = 1  # prctl(2): the signal the kernel sends a process when its parent dies


def die_with_parent(parent, signum=signal.SIGTERM):
    """
    Have the kernel send `signum` to this process when its parent, process `parent`, dies.

    Without it a study killed with SIGKILL leaves its pool workers (and through them
    multiprocessing's resource tracker, which waits for every holder of its pipe) and their runs
    orphaned, blocked for ever. Linux only (prctl PR_SET_PDEATHSIG); elsewhere nothing is done.
    """
    if not sys.platform.startswith('linux'):
        return
    import ctypes
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0) != 0:
        return
    if os.getppid() != parent:  # the parent died before prctl took effect
        os.kill(os.getpid(), signum)


def worker_initializer(parent=None):
    """
    Set up the signals of a process-pool worker of process `parent` (the study).

    Ctrl-C is for the study, which then stops the pool; the runs get it too on a terminal and
    stop through their own handlers. SIGTERM (how the study stops its workers, and what the
    kernel sends when the study dies, see die_with_parent) stops this worker's run, then the
    worker.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def terminate(signum, _frame):
        for child, folder in list(_RUNNING):
            _stop_pid(child.pid)
            shutil.rmtree(folder, ignore_errors=True)
        os._exit(128 + signum)
    signal.signal(signal.SIGTERM, terminate)
    if parent is not None:
        die_with_parent(parent)


# ------------------------------------------------------------------------------ the child
def flat_metrics(m):
    """Return a RunMetrics as flat columns: the scalars, then per joint and per parameter."""
    out = {name: getattr(m, name) for name in SCALAR_METRICS}
    out['peak_tau'], out['peak_psi'] = m.peak_tau, m.peak_psi
    for name in PER_JOINT_METRICS:
        for joint, value in zip(m.joint_names, getattr(m, name)):
            out[f'{name}.{joint}'] = value
    for parameter, value in m.theta_hat_final.items():
        out[f'theta_hat_final.{parameter}'] = value
    return {k: (float(v) if isinstance(v, float) else v) for k, v in out.items()}


SCALAR_METRICS = ('steps', 'end_time', 'settling_time', 'settled', 'steady_complete', 'steady_rms',
                  'steady_max', 'max_ote', 'final_ote')
PER_JOINT_METRICS = ('joint_rms', 'tau_peak', 'tau_rms', 'psi_peak', 'psi_rms')


def execute(task):
    """Make the run in this (fresh) process: graph, bag, metrics; return the result dict."""
    folder = Path.cwd()
    params = folder / 'params.yaml'
    params.write_text(task['params_yaml'])
    bag = Path(task['bag']) if task.get('bag') else folder / 'bag'
    from arm_ftc.parameters import ConfigError, load_config
    from arm_ftc.runner import run_graph
    try:
        config = load_config(params)
        run = run_graph(params, {}, output=bag, overwrite=True)
    except ConfigError as error:
        return {'status': 'invalid', 'reason': one_line(error)}
    except Exception as error:
        return {'status': 'error', 'reason': one_line(f'{type(error).__name__}: {error}')}
    rate = round(run.steps / run.wall_time, 1) if run.wall_time > 0 else None
    result = {'timing': {'wall_time_s': round(run.wall_time, 3), 'steps_per_second': rate}}
    if run.interrupted:
        return dict(result, status='interrupted', reason=f'stopped by {run.interrupted}')
    result.update(status='fault' if run.fault else 'ok',
                  reason=one_line(run.fault) if run.fault else '')
    try:
        from arm_ftc.analysis.metrics import run_metrics
        from arm_ftc.analysis.run import load_run
        trajectory = load_run(bag)
        if len(trajectory.t):
            model = config.model
            metrics = run_metrics(trajectory, band=task['band'], start=task['start'],
                                  name=task.get('name', ''), joint_names=model.joint_names,
                                  parameter_names=model.parameter_names, model=config['model'])
            result['metrics'] = flat_metrics(metrics)
            from arm_ftc.study.figures import ote_bins
            result['ote_bins'] = ote_bins(trajectory, config.steps).tolist()
    except Exception as error:
        reason = f'reading the bag: {type(error).__name__}: {error}'
        result.update(status='error', reason=one_line(reason))
    return result


def main(argv=None):
    """Run the task file argv[0] and write its result to argv[1] (the run's own process)."""
    argv = sys.argv[1:] if argv is None else argv
    task_path, result_path = argv
    task = json.loads(Path(task_path).read_text())
    if task.get('supervisor'):
        die_with_parent(task['supervisor'])  # SIGTERM: the run stops and closes its bag
    result = execute(task)
    temporary = Path(result_path + '.part')
    temporary.write_text(json.dumps(result))
    os.replace(temporary, result_path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
