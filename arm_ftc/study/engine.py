"""
Where the runs execute: a local process pool, or a Dask distributed cluster.

Both look the same to `run_study`: `submit(task)` returns a concurrent.futures.Future of
`execute.run_task(task)` (or of `submit(task, function)`: the batch engine's
`batch.run_batch`), `stop()` abandons what has not started, and `slots` is how many tasks run
at once (the study keeps a few times that many submitted, not all of its runs). The runs
themselves are the same child processes either way (see `execute`), so the engine changes only
where and how many at once, never a row of the table. The batch engines ('batch',
'dask-batch') are these two with batches of runs as their tasks (`batch`) and a sample of graph
runs beside them.

Why Dask and not Ray: Dask distributed is pure Python, installs as two small wheels
(dask, distributed) with no daemon, object store or native runtime of its own; it gives a
`LocalCluster` in-process for tests and laptops and connects to a cluster started with
`dask scheduler` / `dask worker tcp://host:8786` (or dask-jobqueue, dask-kubernetes, ...) by
address, and its `Client.get_executor()` is a plain concurrent.futures Executor, so the study
code is the same for both engines. Ray would bring a large binary wheel, its own raylet and
object store, none of which a study of independent, few-kilobyte results needs.
"""
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import os
import signal
import threading

from arm_ftc.study.execute import run_task, worker_initializer

# StudyError is imported where it is raised: its module (spec) loads the parameters, and
# `arm-ftc --help` reads ENGINES.
ENGINES = ('local', 'dask', 'batch', 'dask-batch')
BATCH_ENGINES = {'batch': 'local', 'dask-batch': 'dask'}  # and where their batches run


def default_workers():
    """Return the number of parallel runs by default: the CPU count."""
    return os.cpu_count() or 1


class LocalEngine:
    """
    Run the tasks on a concurrent.futures.ProcessPoolExecutor with the 'spawn' context.

    'spawn', not 'fork': the study's process may hold ROS or Dask threads, which a fork would
    copy in an undefined state.
    """

    def __init__(self, workers=None):
        self.workers = self.slots = max(1, workers or default_workers())
        self.executor = ProcessPoolExecutor(max_workers=self.workers,
                                            mp_context=multiprocessing.get_context('spawn'),
                                            initializer=worker_initializer,
                                            initargs=(os.getpid(),))
        plural = 's' if self.workers > 1 else ''
        self.description = f'local process pool, {self.workers} worker{plural}'

    def submit(self, task, function=run_task):
        """Start `function(task)` (a run: `execute.run_task`); return its Future."""
        return self.executor.submit(function, task)

    def stop(self):
        """Cancel what has not started; SIGTERM the workers, whose run_task then stops its run."""
        processes = list((getattr(self.executor, '_processes', None) or {}).values())
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            try:
                if process.is_alive():
                    os.kill(process.pid, signal.SIGTERM)
            except (OSError, ValueError):
                pass

    def close(self):
        """Wait for the pool's workers to exit."""
        self.executor.shutdown(wait=True)


class DaskEngine:
    """
    Run the tasks through a Dask distributed Client.

    The client connects to the cluster at `address`, else to a LocalCluster of `workers`
    single-threaded worker processes.
    """

    def __init__(self, workers=None, address=None):
        from arm_ftc.study.spec import StudyError
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise StudyError('--engine dask needs Dask distributed: pip install dask distributed '
                             '(the versions pinned in requirements.txt)') from None
        self.cluster = None
        if address:
            try:
                self.client = Client(address, timeout='30s')
            except (OSError, TimeoutError, ValueError) as error:  # ValueError: not an address
                raise StudyError(f'--address {address}: cannot reach a Dask scheduler '
                                 f"({' '.join(str(error).split())}); give tcp://HOST:PORT"
                                 ) from None
            members = self.client.scheduler_info().get('workers', {}).values()
            threads = sum(w.get('nthreads', 1) for w in members)
            self.description = f'Dask cluster at {address}, {threads} worker threads'
            self.slots = max(1, threads)
        else:
            import logging
            workers = max(1, workers or default_workers())
            # One thread per worker process: each task supervises one run's process. The
            # workers start with Ctrl-C ignored (they inherit it): the study handles it and
            # closes the cluster, instead of every worker printing its KeyboardInterrupt.
            main_thread = threading.current_thread() is threading.main_thread()
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
            try:
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                            processes=True, dashboard_address=None,
                                            silence_logs=logging.ERROR)
            finally:
                if main_thread:
                    signal.signal(signal.SIGINT, previous)
            self.client = Client(self.cluster)
            plural = 'es' if workers > 1 else ''
            self.slots = workers
            self.description = f'Dask LocalCluster, {workers} worker process{plural}'
        self.executor = self.client.get_executor(pure=False)

    def submit(self, task, function=run_task):
        """Start `function(task)` (a run: `execute.run_task`) on the cluster; return its Future."""
        return self.executor.submit(function, task)

    def stop(self):
        """Abandon the tasks that have not started."""
        self.executor.shutdown(wait=False)

    def close(self):
        """Close the client, and the LocalCluster if this engine started one."""
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def open_engine(engine='local', workers=None, address=None):
    """Return the engine named `engine` ('local' or 'dask'); StudyError for a bad choice."""
    from arm_ftc.study.spec import StudyError
    engine = BATCH_ENGINES.get(engine, engine)
    if engine == 'local':
        if address:
            raise StudyError('--address is for --engine dask')
        return LocalEngine(workers)
    if engine == 'dask':
        return DaskEngine(workers, address)
    raise StudyError(f"unknown engine {engine!r}; one of {', '.join(ENGINES)}")
