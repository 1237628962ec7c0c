"""
What the test modules share: paths, child environments, per-worker ROS domains, shared values.

`make test` runs the suite on pytest-xdist workers. Two things follow from that. Graphs whose
nodes discover each other over localhost need a ROS domain no other worker uses at the same
time (`ros_domain_id`); the in-process graphs need none, as the runner isolates them
(ROS_AUTOMATIC_DISCOVERY_RANGE=OFF). And what takes long to make and several tests read (a
colcon workspace, 20 s closed-loop runs) is made once per session, by whichever worker asks
first, and read from disk by the others (`shared`).
"""
import contextlib
import fcntl
import os
from pathlib import Path
import pickle
import signal
import subprocess
import sys
import time
import zlib

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
sys.path.insert(0, str(ROOT))

DOMAINS_PER_WORKER = 7  # ROS domains 1-100 give 14 workers a block of their own
SLOW = os.environ.get('ARM_FTC_SLOW') == '1'  # make test-slow: the tests marked `slow` too


def pytest_configure(config):
    # MuJoCo picks its OpenGL backend when first imported, and the MuJoCo plant tests import it
    # before any `report --video` could choose egl, as the command does on a headless machine.
    if not os.environ.get('DISPLAY') and not os.environ.get('WAYLAND_DISPLAY'):
        os.environ.setdefault('MUJOCO_GL', 'egl')
    # A suite started in the background (nohup, `&` in a script) inherits SIGINT ignored, and
    # children then start with it ignored too: the Ctrl-C tests would signal nothing. Python's
    # own handler here makes every child start with the default disposition again.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


# The modules whose tests start node processes and take seconds each run first, so that the
# xdist workers share them out early and the suite does not end on one worker's long test.
HEAVY_FIRST = ('test_bench.py', 'test_graph_ids.py', 'test_colcon_install.py', 'test_flake8.py',
               'test_faults.py', 'test_graph_runtime.py', 'test_study.py', 'test_defaults.py')


def pytest_collection_modifyitems(config, items):
    """Run HEAVY_FIRST's modules first; skip the tests marked `slow` unless ARM_FTC_SLOW=1."""
    order = {name: rank for rank, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: order.get(item.path.name, len(HEAVY_FIRST)))  # stable
    if SLOW:
        return
    skip = pytest.mark.skip(reason='slow: make test-slow (ARM_FTC_SLOW=1) runs it')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def config_path():
    return lambda name: str(CONFIG / f'{name}.yaml')


def shipped_config(name, **overrides):
    """Return the resolved shipped configuration `name` (config/NAME.yaml) with `overrides`."""
    from arm_ftc.parameters import load_parameter_file, resolve
    given = load_parameter_file(CONFIG / f'{name}.yaml')
    given.update(overrides)
    return resolve(given)


def shipped_run(name, **overrides):
    """Return the ROS-free closed loop's run of shipped_config(name, **overrides), unstopped."""
    from arm_ftc.blocks import simulate
    trajectory = simulate(shipped_config(name, **overrides))
    assert trajectory.stop_reason == '', (name, trajectory.stop_reason)
    return trajectory


def process_pool_map(function, *arguments):
    """map(function, *arguments) on two spawned processes (the slow tests' whole runs)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context('spawn')) as pool:
        return list(pool.map(function, *arguments))


def mcap_bytes(bag):
    """Return the bytes of the bag folder's .mcap file."""
    return next(Path(bag).glob('*.mcap')).read_bytes()


def assert_signals_equal(recorded, oracle):
    """
    Assert that a graph's recorded run is the ROS-free loop's `oracle`, to the bit.

    Every signal of the closed loop; psi but its last step, which the bag holds in the next
    step's joint_states.
    """
    from arm_ftc.core.closed_loop import SIGNALS
    import numpy as np
    for name, _ in SIGNALS:
        graph, loop = recorded[name], oracle[name]
        if name == 'psi':
            graph, loop = graph[:-1], loop[:-1]
        np.testing.assert_array_equal(graph, loop, err_msg=name)


def subprocess_env(**extra):
    """
    Environment for a child Python that imports this checkout's arm_ftc.

    PYTHONFAULTHANDLER makes a child that is stopped with SIGABRT print the stack of every
    thread first, which `NodeProcesses` uses to show where a process hung.
    """
    env = dict(os.environ)
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    env['PYTHONFAULTHANDLER'] = '1'
    env.update(extra)
    return env


def ros_domain_id(offset=0):
    """
    Return a ROS_DOMAIN_ID (1-100) that no other xdist worker of this session uses.

    Each worker has a block of DOMAINS_PER_WORKER IDs; `offset` picks one of its block. The
    blocks start at an offset drawn from the session, so that two sessions on one machine
    (two checkouts tested at once) rarely meet either.
    """
    assert 0 <= offset < DOMAINS_PER_WORKER, offset
    worker = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:])
    session = os.environ.get('PYTEST_XDIST_TESTRUNUID') or str(os.getpid())
    start = zlib.crc32(session.encode())
    return 1 + (start + DOMAINS_PER_WORKER * worker + offset) % 100


@pytest.fixture(scope='session')
def shared(tmp_path_factory):
    """
    Return get(name, make): make(folder)'s value, made once per session across workers.

    The first worker to ask for `name` calls make with an empty folder of its own and stores
    the (picklable) value while it holds the name's lock; a worker asking meanwhile waits for
    it, then reads the stored value. If make raises, nothing is stored.
    """
    root = tmp_path_factory.getbasetemp()
    if 'PYTEST_XDIST_WORKER' in os.environ:
        root = root.parent  # the session's folder, which holds each worker's own
    root = root / 'shared'
    root.mkdir(exist_ok=True)

    def get(name, make):
        stored = root / f'{name}.pickle'
        with open(root / f'{name}.lock', 'w') as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not stored.exists():
                folder = root / name
                folder.mkdir()
                value = make(folder)
                partial = root / f'{name}.part'
                partial.write_bytes(pickle.dumps(value))
                os.replace(partial, stored)
                return value
        return pickle.loads(stored.read_bytes())

    return get


class NodeProcesses:
    """
    Processes of one run, one node each, stderr in a file per process.

    `commands` start at once; `start` adds one later. `wait` waits for some of them to end;
    one that is still running when its timeout expires gets SIGABRT, so that (with
    subprocess_env's PYTHONFAULTHANDLER) its stderr ends with the stack of each of its threads,
    and the assertion names it. `report()` says of every process how and when it ended and what
    it printed last.
    """

    def __init__(self, commands, env, folder):
        self.folder, self.env = Path(folder), env
        self.started = time.monotonic()
        self.processes, self.ended = {}, {}
        for name, argv in commands.items():
            self.start(name, argv)

    def start(self, name, argv):
        with open(self.folder / f'{name}.stderr', 'w') as stderr:
            self.processes[name] = subprocess.Popen(
                argv, env=self.env, cwd=self.folder, stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)

    def __enter__(self):
        return self

    @contextlib.contextmanager
    def killed_on_error(self):
        """Kill every process if the block raises (before the processes are used as a context)."""
        try:
            yield
        except BaseException:
            self.kill()
            raise

    def __exit__(self, *_exc):
        self.kill()

    def __getitem__(self, name):
        return self.processes[name]

    def poll(self):
        for name, process in self.processes.items():
            if name not in self.ended and process.poll() is not None:
                self.ended[name] = time.monotonic() - self.started
        return self.ended

    def wait(self, names=None, timeout=120.0, what='to end'):
        """
        Wait up to `timeout` s for `names` (default: all) to end; return their exit statuses.

        On timeout, the stragglers are stopped with SIGABRT and an AssertionError names them
        and `what` they were waited for, with the report.
        """
        names = list(self.processes) if names is None else list(names)
        deadline = time.monotonic() + timeout
        while any(n not in self.poll() for n in names) and time.monotonic() < deadline:
            time.sleep(0.05)
        running = [n for n in names if n not in self.poll()]
        if running:
            for name in running:
                self.processes[name].send_signal(signal.SIGABRT)
            for name in running:
                try:
                    self.processes[name].wait(10)
                except subprocess.TimeoutExpired:
                    self.processes[name].kill()
            raise AssertionError(f"{', '.join(running)} still running {timeout:g} s after "
                                 f'the wait began {what}; each was sent SIGABRT, which '
                                 f'ends its stderr with its stacks\n{self.report(lines=60)}')
        return {n: self.processes[n].returncode for n in names}

    def stderr(self, name):
        return (self.folder / f'{name}.stderr').read_text(errors='replace')

    def wait_for_line(self, name, text, timeout=120.0):
        """Wait up to `timeout` s until the stderr of `name` holds `text`; fail if any ended."""
        deadline = time.monotonic() + timeout
        while text not in self.stderr(name):
            assert time.monotonic() < deadline and not self.poll(), (
                f'no {text!r} from {name} after {timeout:g} s\n{self.report()}')
            time.sleep(0.05)

    def report(self, lines=8):
        """Each process: exit status and when it ended (s after the start), last stderr lines."""
        self.poll()
        parts = []
        for name, process in self.processes.items():
            if name in self.ended:
                state = f'exit {process.returncode} at {self.ended[name]:.1f} s'
            else:
                state = 'still running'
            tail = self.stderr(name).strip().splitlines()[-lines:]
            parts.append(f'--- {name}: {state}\n' + '\n'.join(tail))
        return '\n'.join(parts)

    def kill(self):
        for process in self.processes.values():
            if process.poll() is None:
                process.kill()
            process.wait()


def start_in_stages(commands, env, folder, first=('plant',), timeout=120.0):
    """
    Return the NodeProcesses of `commands`: those named in `first`, then the others.

    The others start once each of the first logs that it waits for its peers. The plant first:
    its DISCOVERY_SETTLE (nodes/plant.py: no step 0 sooner after it started) runs while the
    others start. The plant last: the others get that settle to match one another, which each
    one's first message waits for, up to peer_timeout; with a short one (a test that waits it
    out), the plant starts last.
    """
    processes = NodeProcesses({name: commands[name] for name in first}, env, folder)
    with processes.killed_on_error():
        for name in first:
            processes.wait_for_line(name, 'waiting for', timeout)
        for name, argv in commands.items():
            if name not in first:
                processes.start(name, argv)
    return processes


def sigkill_writer(script, directory):
    """
    Run `script` in a child, SIGKILL it once it is ready, return the unfinished .mcap it leaves.

    `script` is Python source that writes a bag into argv[1] and prints READY.
    """
    proc = subprocess.Popen([sys.executable, '-c', script, str(directory)], stdout=subprocess.PIPE,
                            env=subprocess_env(), text=True)
    try:
        assert proc.stdout.readline().strip() == 'READY'
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (Path(directory) / 'metadata.yaml').exists()
    return Path(directory) / f'{Path(directory).name}_0.mcap'
