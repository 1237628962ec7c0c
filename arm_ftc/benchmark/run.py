"""
`arm-ftc bench`: the loop's speed in each placement, and what recording and analysis cost.

A benchmark, not a test: it prints a table with the targets beside the figures and writes the
figures to JSON. Every timed figure is the median of `repeats` runs; the ratios of one placement
to another are taken from runs made side by side (interleaved), so a noisy machine shifts both.

1. core      the ROS-free closed loop (`blocks.simulate`): steps per second.
2. graph     the node graph in one process, recording (`runner.run_graph(..., output=)`, as
             `arm-ftc sim` runs it: the nodes and the recorder handed their messages in-process,
             nodes.in_process): steps per second, real-time factor, time per step over the core
             loop's. Measured again with every message over DDS (`transport="dds"`), as in
             `--join-network` runs, side by side (`graph_dds`; not a target).
3. processes one node per process (plant, reference, command_filter, controller, recorder), with
             ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, on the environment's ROS_DOMAIN_ID, else on
             a domain the bench finds free (`bench_domain`). The wall time from starting the five
             processes to the exit of the last one includes start-up and discovery; a short and a
             long run cancel it: time per step = (T_long - T_short) / (steps_long - steps_short).
             Each bag must hold every step, and the long run's q must equal the one-process
             graph's, bit for bit.
4. recorder  the recorder's bag writing alone, with the CDR bytes of a real recorded run, one call
             of 9 messages a step as the recorder makes it, from the first write to the bag
             closed: mcap's Writer in-process (BagWriter.write_many), messages per second; beside
             it, in the same repeats, BackgroundBagWriter as the recorder writes through it
             (batches over a pipe to a writer process, nodes.writer_process): messages per CPU
             second of the caller's process (what the steps pay to hand their rows over) and per
             second of wall time (until the writer process has closed the bag). Its writer
             process has started before the first write, as the recorder's has before step 0.
5. report    `arm-ftc report` in a subprocess on a synthetic bag of a million messages or more
             (a real short run's messages repeated with increasing times and stamps): seconds
             and peak resident memory.
6. memory    peak resident memory of `arm-ftc sim` runs of 20 s and 200 s, each in a subprocess,
             the two at once.
7. split     a step split in two (arm_ftc.benchmark.split): the middleware's floor, the graph's
             messages over DDS with empty callbacks (in one process with the recorder's messages
             handed over in-process; one stand-in per process with a subscribed stand-in
             recorder), and our nodes called directly with no middleware. The one-process graph
             over DDS takes about their sum a step, so the floor bounds it: its time per step over
             the core's is at least (floor + core) / core. The in-process graph runs close to
             `direct` (the executor's dispatch is what it adds).
8. mujoco    the MuJoCo plant beside the model plant (arm_ftc.benchmark.mujoco): each plant's
             `step` alone on the two-link and the six-joint arm, and the six-joint arm's core
             loop and one-process graph with recording on the MuJoCo engine and on the model
             engine, side by side, wall and CPU time.

`--quick` (QUICK) is a smoke test of every section's code, its figures not meaningful: a few
dozen steps a run and the fewest child processes (see QUICK); the full bench (FULL) measures
everything above.
"""
from concurrent.futures import ThreadPoolExecutor
import json
import math
import os
from pathlib import Path
import platform
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time

from arm_ftc import topics
from arm_ftc.analysis.run import load_run
from arm_ftc.bag.reader import bag_metadata, bag_topics, read_raw
from arm_ftc.bag.writer import BagWriter
from arm_ftc.benchmark import core as core_arms, EXAMPLES, realtime, split, urdf
from arm_ftc.benchmark import mujoco as mujoco_bench
from arm_ftc.blocks import simulate
from arm_ftc.nodes.recorder import CONFIG_RECORD
from arm_ftc.nodes.writer_process import BackgroundBagWriter
from arm_ftc.parameters import ConfigError, load_config
from arm_ftc.runner import run_graph
import numpy as np
import rclpy
from rclpy.signals import SignalHandlerOptions
import yaml

MUJOCO_ARM = mujoco_bench.ARMS[mujoco_bench.GRAPH_ARM]  # the arm of the MuJoCo graph's target
NODE_PROCESSES = ('plant', 'reference', 'command_filter', 'controller', 'recorder')
ROOT = Path(__file__).resolve().parents[2]  # the directory that holds the arm_ftc package

# Durations in simulated seconds (at the configured 1 ms period) and sizes.
FULL = {'core_duration': 20.0, 'graph_duration': 20.0, 'process_short': 1.0,
        'process_long': 6.0, 'writer_steps': 50_000, 'template_duration': 1.0,
        'report_messages': 1_000_000, 'memory_short': 20.0, 'memory_long': 200.0,
        'floor_steps': 20_000, 'floor_process_steps': 6_000, 'arms_duration': 2.0,
        'realtime_duration': 5.0, 'realtime_processes': True, 'arms_one_child': False,
        'mujoco_duration': 5.0}
# Quick, a smoke test: each section's code runs, as briefly as it can, with the fewest child
# processes: a few dozen steps a run, one launch of the node processes (the long run alone, so
# its time per step includes the start-up: process_short 0), all arms timed in one child
# (arms_one_child), and the real-time section in one process only (no realtime_processes).
QUICK = {'core_duration': 0.05, 'graph_duration': 0.05, 'process_short': 0.0,
         'process_long': 0.05, 'writer_steps': 500, 'template_duration': 0.02,
         'report_messages': 500, 'memory_short': 0.02, 'memory_long': 0.05,
         'floor_steps': split.WARM_UP_STEPS + 50,
         'floor_process_steps': split.WARM_UP_STEPS + 50, 'arms_duration': 0.03,
         'realtime_duration': 0.05, 'realtime_processes': False, 'arms_one_child': True,
         'mujoco_duration': 0.03}

TARGETS = {
    'graph_steps_per_second': ('>=', 5000.0, 'one-process graph with recording, steps/s'),
    'graph_to_core_time_per_step': ('<=', 2.5, "one-process graph's time per step / core loop's"),
    'processes_steps_per_second': ('>=', 1000.0, 'one node per process, steps/s'),
    'memory_ratio': ('<=', 1.2, 'peak RSS of a 200 s run / a 20 s run'),
    'report_seconds': ('<', 10.0, 'report on the million-message bag, s'),
    'six_graph_to_six_core': ('<=', urdf.TARGETS['six_graph_to_six_core'],
                              "six-joint graph's time per step / its core loop's"),
    'six_graph_to_two_graph': ('<=', urdf.TARGETS['six_graph_to_two_graph'],
                               "six-joint graph's time per step / the two-joint graph's"),
    'chain7_to_chain2': ('<=', core_arms.TARGETS['chain7_to_chain2'][1],
                         "core: 7-joint chain's time per step / the 2-joint chain's"),
    'core_to_base': ('<=', core_arms.TARGETS['base_ratio'][1],
                     "core's time per step / the base checkout's (--base)"),
    'real_time_skipped': ('<', realtime.TARGET,
                          'one process at real_time_factor 1.0: share of steps skipped or late '
                          '(at load <= 2)'),
    'mujoco_graph_to_mujoco_core': ('<=', mujoco_bench.TARGETS['mujoco_graph_to_mujoco_core'],
                                    "six-joint graph's time per step / its core loop's, "
                                    'MuJoCo engine'),
}


# ----------------------------------------------------------------------------------- helpers
def _median(values):
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return statistics.median(values) if values else None


def _child_env(**extra):
    """Return the environment of a child Python that imports this arm_ftc, installed or not."""
    env = dict(os.environ)
    env['PYTHONPATH'] = str(ROOT) + (os.pathsep + env['PYTHONPATH']
                                     if env.get('PYTHONPATH') else '')
    env.update({k: str(v) for k, v in extra.items()})
    return env


RECORDER_GRACE = 10.0  # s the recorder may take to finish after the loop's four nodes ended


DOMAINS = range(102)  # ROS 2's advice on Linux: higher ones reach into the ephemeral ports


def domain_id(pid=None):
    """Return the bench's own ROS domain, from its pid, in DOMAINS."""
    return (os.getpid() if pid is None else pid) % len(DOMAINS)


def requested_domain(environ=None):
    """
    Return the ROS domain that ROS_DOMAIN_ID sets in `environ` (default os.environ), or None.

    Unset or empty, it sets none. Raise ConfigError for anything but an integer in DOMAINS.
    """
    text = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '')
    if not text:
        return None
    if not (text.isascii() and text.isdigit() and int(text) in DOMAINS):
        raise ConfigError(f'ROS_DOMAIN_ID={text!r}: the bench runs on that domain, which must be '
                          f'an integer in {DOMAINS[0]}..{DOMAINS[-1]} (unset, the bench picks '
                          'a free one)')
    return int(text)


def bench_domain(environ=None):
    """
    Return (the ROS domain of the bench's node processes, where it came from).

    The user's ROS_DOMAIN_ID when it is set (the user chose it: it is taken as it is), else the
    first domain free_domain finds from the bench's own (domain_id).
    """
    requested = requested_domain(environ)
    if requested is not None:
        return requested, 'ROS_DOMAIN_ID'
    return free_domain(domain_id()), 'free'


def free_domain(first, tries=6, listen=1.0):
    """
    Return the first of first, first+1, ... (mod len(DOMAINS)) with no node on this host.

    A domain is free when no node is seen on it within `listen` s; `first` is returned when
    every one tried is busy. Another run on the same domain would mix its messages with the
    bench's (the nodes have the same names and topics).
    """
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        for i in range(tries):
            domain = (first + i) % len(DOMAINS)
            context = rclpy.Context()
            rclpy.init(args=[], context=context, domain_id=domain,
                       signal_handler_options=SignalHandlerOptions.NO)
            try:
                node = rclpy.create_node(f'arm_ftc_bench_probe_{os.getpid()}', context=context)
                time.sleep(listen)
                others = [n for n, _ns in node.get_node_names_and_namespaces()
                          if n != node.get_name()]
                node.destroy_node()
            finally:
                rclpy.shutdown(context=context)
            if not others:
                return domain
        return first
    finally:
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved


def _config(config_path, duration):
    return load_config(config_path, {'duration': duration})


def _kill(process, grace=5.0):
    """SIGINT first (a recorder then closes its bag), then SIGKILL."""
    if process.poll() is not None:
        return
    try:
        process.send_signal(signal.SIGINT)
        process.wait(grace)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    except ProcessLookupError:
        pass


# Runs a command and writes "exit-status wall-s peak-RSS-KiB" to argv[1]. A child's ru_maxrss
# counts the memory of the process it was exec'd from (Linux keeps the larger of the old and the
# new image's peak), so a child started straight from the bench, large after its runs, would
# report the bench's peak: this small launcher stands in between.
_LAUNCHER = r"""
import os, signal, sys, time
out, timeout, argv = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
start = time.perf_counter()
pid = os.posix_spawn(argv[0], argv, os.environ)
def stop(signum, frame):
    os.kill(pid, signal.SIGINT if signum == signal.SIGALRM else signum)
    signal.signal(signal.SIGALRM, lambda *a: os.kill(pid, signal.SIGKILL))
    signal.alarm(5)
for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
    signal.signal(signum, stop)
signal.alarm(max(1, int(timeout)))
_, status, usage = os.wait4(pid, 0)
wall = time.perf_counter() - start
with open(out, "w") as f:
    f.write(f"{os.waitstatus_to_exitcode(status)} {wall!r} {usage.ru_maxrss}\n")
"""


def run_measured(argv, env, cwd, timeout):
    """
    Run a child to its end; return (exit status, wall s, peak RSS in MiB, stdout, stderr).

    The peak RSS is the child's own (os.wait4 in a small launcher, see _LAUNCHER), not the
    largest of all children that getrusage(RUSAGE_CHILDREN) gives; the wall time is taken by the
    launcher from the child's spawn to its exit. A child still running after `timeout` s gets
    SIGINT, 5 s later SIGKILL, and the exit status None.
    """
    cwd = Path(cwd)
    result = cwd / 'child.measure'
    result.unlink(missing_ok=True)
    out, err = open(cwd / 'child.stdout', 'w+'), open(cwd / 'child.stderr', 'w+')
    try:
        launcher = [sys.executable, '-c', _LAUNCHER, str(result), repr(float(timeout)), *argv]
        subprocess.run(launcher, env=env, cwd=cwd, stdout=out, stderr=err, timeout=timeout + 30)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    finally:
        out.close()
        err.close()
    if not result.exists():
        return None, None, None, stdout, stderr
    status, wall, rss_kib = result.read_text().split()
    status = int(status)
    timed_out = float(wall) >= timeout and status != 0
    # ru_maxrss is in KiB on Linux
    return (None if timed_out else status), float(wall), int(rss_kib) / 1024.0, stdout, stderr


def _tail(text, lines=4):
    return ' | '.join(text.strip().splitlines()[-lines:])


# ------------------------------------------------------------------------ 1. and 2.: in process
def time_core(config_path, duration):
    """Run the ROS-free closed loop; return (steps, wall s, stop reason)."""
    config = _config(config_path, duration)
    start = time.perf_counter()
    trajectory = simulate(config)
    wall = time.perf_counter() - start
    return len(trajectory.t), wall, trajectory.stop_reason


def time_graph(config_path, duration, output, overrides=None, transport=None):
    """Run the one-process graph, recording into `output`; return (steps, wall s, fault)."""
    result = run_graph(config_path, {'duration': duration, **(overrides or {})}, output=output,
                       overwrite=True, transport=transport)
    return result.steps, result.wall_time, result.fault or result.interrupted


def bench_in_process(config_path, duration_core, duration_graph, repeats, work):
    """
    Time the core loop, the one-process graph in-process and over DDS, side by side.

    The graph runs as the runner runs an isolated one (its messages in-process), then with every
    message over DDS; the three are interleaved so that each trio ran side by side. The order
    rotates between trios: in one process the later of back-to-back runs tends to be the faster,
    which a fixed order would credit to one side of a ratio.
    """
    runs = {'core': [], 'in_process': [], 'dds': []}
    ratios = {'in_process': [], 'dds': []}
    steps, problems = {}, []
    period = _config(config_path, duration_graph)['control_period']
    for repeat in range(repeats):
        order = list(runs)[repeat % 3:] + list(runs)[:repeat % 3]
        walls = {}
        for what in order:
            if what == 'core':
                steps[what], walls[what], problem = time_core(config_path, duration_core)
            else:
                steps[what], walls[what], problem = time_graph(
                    config_path, duration_graph, work / f'graph_{what}_{repeat}', transport=what)
            runs[what].append(steps[what] / walls[what])
            problems += [problem] if problem else []
        for what in ratios:
            ratios[what].append((walls[what] / steps[what]) / (walls['core'] / steps['core']))

    def graph(what):
        rate = _median(runs[what])
        return {'duration_s': duration_graph, 'steps': steps[what], 'transport': what,
                'steps_per_second': rate, 'real_time_factor': rate * period if rate else None,
                'time_per_step_ratio_to_core': _median(ratios[what]),
                'runs_ratio_to_core': ratios[what], 'runs_steps_per_second': runs[what],
                'problems': problems}
    core = {'duration_s': duration_core, 'steps': steps['core'],
            'steps_per_second': _median(runs['core']), 'runs_steps_per_second': runs['core']}
    return core, graph('in_process'), graph('dds')


# ------------------------------------------------------------------- 3.: one node per process
def run_processes(config_path, duration, bag, env, cwd, timeout, overrides=None):
    """Start the five node processes at once; return (wall s to the last exit, status, errors)."""
    cwd = Path(cwd)
    cwd.mkdir(parents=True, exist_ok=True)
    processes, logs = {}, {}
    start = time.perf_counter()
    for name in NODE_PROCESSES:
        argv = [sys.executable, '-m', f'arm_ftc.nodes.{name}', '--ros-args', '--params-file',
                str(config_path), '-p', f'duration:={duration!r}', '-p', 'wait_for_recorder:=true',
                '-p', f'recorder.output:={bag}', '-p', 'recorder.overwrite:=true']
        for key, value in (overrides or {}).items():
            argv += ['-p', f'{key}:={value}']
        logs[name] = open(cwd / f'{name}.stderr', 'w+')
        processes[name] = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                                           stderr=logs[name], start_new_session=True)
    deadline = start + timeout
    ended = {}
    graph_ended = None  # when the four nodes of the loop had all ended
    while len(ended) < len(processes):
        now = time.perf_counter()
        for name, process in processes.items():
            if name not in ended and process.poll() is not None:
                ended[name] = now
        if any(processes[n].returncode for n in ended) or now > deadline:
            break  # one failed or the run hangs: the others wait for it in vain
        if graph_ended is None and all(n in ended for n in NODE_PROCESSES if n != 'recorder'):
            graph_ended = now
        if graph_ended is not None and now - graph_ended > RECORDER_GRACE:
            break  # the recorder waits for messages that will not come any more
        time.sleep(0.005)
    wall = max(ended.values()) - start if len(ended) == len(processes) else None
    for process in processes.values():
        _kill(process)  # SIGINT: a recorder still running closes its bag
    statuses, errors = {}, {}
    for name, process in processes.items():
        statuses[name] = process.returncode if name in ended else None
        logs[name].seek(0)
        text = logs[name].read()
        logs[name].close()
        if statuses[name] is None:
            errors[name] = ("stopped: still waiting %.0f s after the loop's nodes ended%s"
                            % (RECORDER_GRACE, (': ' + _tail(text)) if text.strip() else '')
                            if graph_ended is not None and name == 'recorder' else
                            f"stopped by the bench{': ' + _tail(text) if text.strip() else ''}")
        elif statuses[name] != 0:
            errors[name] = f'exit {statuses[name]}: {_tail(text)}'
    return wall, statuses, errors


def free_running_processes(domain):
    """Return a function that runs one node per process at real_time_factor 1.0 (realtime)."""
    def run(config_path, duration, work):
        work = Path(work)
        load = os.getloadavg()[0]
        overrides = {key: str(value).lower() for key, value in realtime.FREE_RUNNING.items()}
        _wall, _statuses, errors = run_processes(config_path, duration, work / 'bag',
                                                 _processes_env(domain, work), work / 'logs',
                                                 60.0 + 3 * duration, overrides)
        return realtime.from_run_info(work / 'bag', load,
                                      '; '.join(f'{n}: {e}' for n, e in errors.items()))
    return run


def bag_complete(bag, steps):
    """Tell whether every topic of the graph holds `steps` messages and the bag is closed."""
    try:
        counts = {name: entry['message_count'] for name, entry in bag_topics(bag).items()}
    except Exception:  # unfinished or missing bag
        return False
    return len(counts) == len(topics.TOPICS) and all(c == steps for c in counts.values())


def same_q(bag_a, bag_b):
    """Tell whether two bags hold the same q, bit for bit."""
    try:
        a, b = load_run(bag_a)['q'], load_run(bag_b)['q']
    except Exception:
        return False
    return a.shape == b.shape and bool(np.array_equal(a, b))


def _processes_env(domain, work):
    env = _child_env(ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                     ROS_LOG_DIR=work / 'ros_log')
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; rmw warns when both are set
    return env


def bench_processes(config_path, short, long, repeats, work,
                    domain, overrides=None, tag='processes'):
    """
    Time one node per process, from a short and a long run (see the module's docstring).

    With `short` 0 (--quick) only the long run is made: its time per step then includes the
    start-up, and start_up_s is None.
    """
    config_l = _config(config_path, long)
    period, steps_l = config_l['control_period'], config_l.steps
    steps_s = _config(config_path, short).steps if short else 0
    env = _processes_env(domain, work)
    walls = {'short': [], 'long': []}
    per_step, complete, errors = [], True, {}
    last_long = None
    for repeat in range(repeats):
        pair = {'short': 0.0}  # no short run: nothing of the start-up is cancelled
        for kind, duration, steps in (('short', short, steps_s), ('long', long, steps_l)):
            if not duration:
                continue
            bag = work / f'{tag}_{kind}_{repeat}'
            timeout = 60.0 + 0.05 * steps  # start-up plus 50 ms a step: a hang, not a slow run
            wall, statuses, failed = run_processes(config_path, duration, bag, env,
                                                   work / f'{tag}_logs_{kind}_{repeat}', timeout,
                                                   overrides)
            ok = wall is not None and not failed and bag_complete(bag, steps)
            complete = complete and ok
            if failed:
                errors.update({f'{kind} {repeat}: {n}': e for n, e in failed.items()})
            elif not ok:
                errors[f'{kind} {repeat}'] = 'the bag does not hold every step'
            walls[kind].append(wall)
            pair[kind] = wall if ok else None
            if kind == 'long' and ok:
                last_long = bag
        if pair['short'] is not None and pair['long'] is not None:
            per_step.append((pair['long'] - pair['short']) / (steps_l - steps_s))
    time_per_step = _median(per_step)
    placement = False
    if last_long is not None:
        # the same parameters in one process, recorded: the q of both bags must be equal
        try:
            _steps, _wall, fault = time_graph(config_path, long,
                                              work / f'{tag}_reference_graph', overrides)
        except Exception as error:  # noted; the timings above stand
            fault = f'{type(error).__name__}: {error}'
        if fault:
            errors['one-process reference run'] = _tail(str(fault), 2)
        placement = not fault and same_q(last_long, work / f'{tag}_reference_graph')
    valid = time_per_step is not None and time_per_step > 0
    short_wall = _median(walls['short'])
    return {'short_duration_s': short, 'long_duration_s': long, 'short_steps': steps_s,
            'long_steps': steps_l, 'runs_short_wall_s': walls['short'],
            'runs_long_wall_s': walls['long'], 'runs_time_per_step_s': per_step,
            'time_per_step_s': time_per_step,
            'steps_per_second': 1.0 / time_per_step if valid else None,
            'real_time_factor': period / time_per_step if valid else None,
            'start_up_s': (short_wall - steps_s * time_per_step)
            if valid and short_wall is not None else None,
            'complete': complete, 'placement_independent': placement, 'ros_domain_id': domain,
            'errors': errors}


# --------------------------------------------------------------------------------- 7.: split
def bench_step_split(config_path, steps, process_steps, direct_duration, repeats, work, env):
    """
    Time the middleware's floor and our nodes with no middleware (arm_ftc.benchmark.split).

    The floor in one process, then across processes, and the direct run: medians of `repeats`.
    """
    model = _config(config_path, 1.0).model
    floor, direct = [], []
    for repeat in range(repeats):
        floor.append(split.measure_in_process(model, steps)['steps_per_second'])
        done, seconds = split.measure_direct(config_path, direct_duration,
                                             work / f'direct_{repeat}')
        direct.append(done / seconds)
    processes = [split.measure_processes(config_path, process_steps, env) for _ in range(repeats)]
    floor_rate, direct_rate = _median(floor), _median(direct)
    return {'floor_steps': steps, 'floor_process_steps': process_steps,
            'direct_duration_s': direct_duration,
            'in_process_steps_per_second': floor_rate, 'runs_in_process': floor,
            'direct_steps_per_second': direct_rate, 'runs_direct': direct,
            # what the one-process graph would run if its two halves simply added
            'added_steps_per_second': 1.0 / (1.0 / floor_rate + 1.0 / direct_rate),
            'processes_steps_per_second': _median(processes), 'runs_processes': processes}


# ----------------------------------------------------------------------------- 4.: recorder
def record_template(config_path, duration, bag):
    """Record a short real run; return its [(topic, data)] per step (recorder order), types."""
    steps, _wall, fault = time_graph(config_path, duration, bag)
    if fault:
        raise RuntimeError(f'template run failed: {fault}')
    by_time = {}
    types = {}
    for message in read_raw(bag):
        by_time.setdefault(message.log_time_ns, []).append((message.topic, message.data))
        types[message.topic] = message.type_name
    rows = [by_time[t] for t in sorted(by_time)]
    return rows, types


def _add_topics(writer, types):
    """Add every topic of `types` ({name: type name}) to a BagWriter, with the graph's QoS."""
    for name, type_name in types.items():
        writer.add_topic(name, type_name, [topics.GRAPH_QOS])


WRITER_START_TIMEOUT = 60.0  # s a writer process may take to open its bag on a loaded machine


def started_background_writer(directory):
    """
    Return a BackgroundBagWriter of `directory` once its writer process has opened the bag.

    Also return the seconds that took. The writer process makes the .mcap file when it makes its
    BagWriter, its first call, after its imports.
    """
    start = time.perf_counter()
    writer = BackgroundBagWriter(directory, overwrite=True)
    while not writer.mcap_path.exists():
        if time.perf_counter() - start > WRITER_START_TIMEOUT:
            writer.close()  # raises BagWriteError when the writer process ended
            raise RuntimeError(f'the writer process did not open {writer.mcap_path} within '
                               f'{WRITER_START_TIMEOUT:g} s')
        time.sleep(0.001)
    return writer, time.perf_counter() - start


def time_writer(writer, types, step_rows):
    """
    Write `step_rows` with `writer`, one write_many a step, and close it.

    Return (CPU s of this process, wall s), both from the first write to the bag closed; the
    topics are added before, as the recorder adds them at its start-up. Of a
    BackgroundBagWriter the CPU time is what the caller's process pays to hand the rows over
    (its write_many calls and its sender thread's pickling), and its wall time is not: a caller
    that writes as fast as this one outruns the writer process, which then holds it up.
    """
    _add_topics(writer, types)
    write_many = writer.write_many
    cpu, start = time.process_time(), time.perf_counter()
    for rows in step_rows:
        write_many(rows)
    writer.close()
    return time.process_time() - cpu, time.perf_counter() - start


def bench_writer(template, types, steps, period_ns, repeats, work):
    """
    Time the recorder's bag writing: mcap's Writer in-process and BackgroundBagWriter.

    One write_many call a step with a row per topic, as the recorder makes them, for each
    writer in turn in every repeat (the order alternates). The two bags must be equal, byte
    for byte, as BackgroundBagWriter promises.
    """
    # the rows are made beforehand: the figures are the writers' alone
    step_rows = [[(topic, data, i * period_ns) for topic, data in template[i % len(template)]]
                 for i in range(steps)]
    messages = sum(len(r) for r in step_rows)
    rates, handed, closed, start_ups, same, size = [], [], [], [], True, 0
    for repeat in range(repeats):
        bags = {}
        order = ('in_process', 'background') if repeat % 2 == 0 else ('background', 'in_process')
        for kind in order:
            directory = work / f'writer_{repeat}' / kind / 'bag'  # one name: the same bytes
            if kind == 'in_process':
                _cpu, wall = time_writer(BagWriter(directory, overwrite=True), types, step_rows)
                rates.append(messages / wall)
            else:
                writer, start_up = started_background_writer(directory)
                cpu, wall = time_writer(writer, types, step_rows)
                start_ups.append(start_up)
                handed.append(messages / cpu)
                closed.append(messages / wall)
            bags[kind] = next(directory.glob('*.mcap')).read_bytes()
        same = same and bags['in_process'] == bags['background']
        size = len(bags['in_process'])
    return {'topics': len(types), 'steps': steps, 'messages': messages,
            'cdr_bytes_per_step': sum(len(d) for _t, d in template[0]),
            'bag_bytes': size, 'messages_per_second': _median(rates),
            'steps_per_second': _median(rates) / len(types) if rates else None,
            'runs_messages_per_second': rates,
            'background_handover_messages_per_cpu_second': _median(handed),
            'background_messages_per_second': _median(closed),
            'background_start_up_s': _median(start_ups),
            'background_same_bytes': same,
            'runs_background_handover_messages_per_cpu_second': handed,
            'runs_background_messages_per_second': closed,
            'runs_background_start_up_s': start_ups}


# ------------------------------------------------------------------------------- 5.: report
_STAMPED = ('sensor_msgs/msg/JointState', 'rosgraph_msgs/msg/Clock')
_STAMP = struct.Struct('<iI')  # after the 4-byte CDR header: sec, nanosec (Header.stamp / Clock)


def write_long_bag(template, types, template_bag, steps, period_ns, directory):
    """
    Write a bag of `steps` synthetic steps; return the number of messages.

    The template's steps are repeated with increasing log times, the stamps of JointState and
    Clock rewritten to match, and the template's parameter record given the long run's duration.
    """
    record = bag_metadata(template_bag)[CONFIG_RECORD]
    document = yaml.safe_load(record['parameters_yaml'])
    document['/**']['ros__parameters']['duration'] = steps * period_ns / 1e9
    # which messages carry a stamp equal to their log time (patch those, and only those)
    stamped = [[types[topic] in _STAMPED and len(data) >= 12
                and _STAMP.unpack_from(data, 4) == divmod(k * period_ns, 1_000_000_000)
                for topic, data in rows] for k, rows in enumerate(template)]
    with BagWriter(directory, overwrite=True) as writer:
        _add_topics(writer, types)
        writer.add_metadata(CONFIG_RECORD,
                            {'parameters_yaml': yaml.safe_dump(document, sort_keys=False)})
        for i in range(steps):
            k = i % len(template)
            t = i * period_ns
            stamp = divmod(t, 1_000_000_000)
            rows = []
            for (topic, data), patch in zip(template[k], stamped[k]):
                if patch:
                    data = bytearray(data)
                    _STAMP.pack_into(data, 4, *stamp)
                rows.append((topic, data, t))
            writer.write_many(rows)
    return sum(len(r) for r in template[:1]) * steps


def bench_report(bag, repeats, work):
    """Time `arm-ftc report` on `bag` in a child process; its seconds and peak RSS."""
    argv = [sys.executable, '-m', 'arm_ftc.cli', 'report', str(bag),
            '--out', str(work / 'report_figures')]
    walls, peaks, errors = [], [], []
    for _ in range(repeats):
        status, wall, rss, _out, err = run_measured(
            argv, _child_env(MPLBACKEND='Agg'), work, timeout=600)
        if status != 0:
            errors.append(f'exit {status}: {_tail(err)}')
            continue
        walls.append(wall)
        peaks.append(rss)
    return {'seconds': _median(walls), 'peak_rss_mib': max(peaks) if peaks else None,
            'runs_seconds': walls, 'runs_peak_rss_mib': peaks, 'errors': errors}


# ------------------------------------------------------------------------------- 6.: memory
def peak_rss_of_sim(config_path, duration, work):
    """Run `arm-ftc sim` in a child process; return (peak RSS in MiB, wall s, error or '')."""
    work.mkdir(parents=True, exist_ok=True)
    argv = [sys.executable, '-m', 'arm_ftc.cli', 'sim', '--params-file', str(config_path),
            '--duration', repr(duration), '--output', str(work / 'bag'), '--overwrite']
    status, wall, rss, _out, err = run_measured(argv, _child_env(), work,
                                                timeout=120 + 0.05 * duration * 1000)
    return rss, wall, (f'exit {status}: {_tail(err)}' if status != 0 else '')


def bench_memory(config_path, short, long, work):
    """
    Compare the peak RSS of a short and a long `arm-ftc sim` run.

    The two run at once: each child's peak is its own, and neither is timed.
    """
    with ThreadPoolExecutor(2) as pool:
        runs = [pool.submit(peak_rss_of_sim, config_path, duration, work / f'memory_{kind}')
                for kind, duration in (('short', short), ('long', long))]
        (rss_s, wall_s, err_s), (rss_l, wall_l, err_l) = (run.result() for run in runs)
    ok = rss_s and rss_l and not err_s and not err_l
    return {'short_duration_s': short, 'long_duration_s': long, 'short_peak_rss_mib': rss_s,
            'long_peak_rss_mib': rss_l, 'short_wall_s': wall_s, 'long_wall_s': wall_l,
            'ratio': rss_l / rss_s if ok else None, 'errors': [e for e in (err_s, err_l) if e]}


# ------------------------------------------------------------------------------------ bench
# the fields of each section, None when the section failed (its "error" says why)
SECTION_FIELDS = {
    'core': ('duration_s', 'steps', 'steps_per_second'),
    'graph': ('duration_s', 'steps', 'steps_per_second', 'real_time_factor',
              'time_per_step_ratio_to_core'),
    'processes': ('steps_per_second', 'real_time_factor', 'time_per_step_s', 'start_up_s',
                  'complete', 'placement_independent', 'ros_domain_id', 'errors'),
    'memory': ('short_duration_s', 'long_duration_s', 'short_peak_rss_mib', 'long_peak_rss_mib',
               'ratio', 'errors'),
    'split': ('in_process_steps_per_second', 'direct_steps_per_second', 'added_steps_per_second',
              'processes_steps_per_second', 'ratio_to_core_bound'),
    'recorder': ('topics', 'messages', 'messages_per_second',
                 'background_handover_messages_per_cpu_second', 'background_messages_per_second',
                 'background_start_up_s', 'background_same_bytes'),
    'report': ('messages', 'seconds', 'peak_rss_mib', 'errors'),
}


def _guarded(log, what, function, *args):
    """
    Return function(*args), or, when it raises, every section field as None and the error.

    One broken section (a graph that crashes, a missing file) must not cost the others.
    """
    try:
        return function(*args)
    except Exception as error:  # reported in the table and the JSON, not raised
        text = f'{type(error).__name__}: {_tail(str(error), 2)}'
        log(f'[bench] {what} failed: {text}')
        fields = {k for keys in SECTION_FIELDS.values() for k in keys}
        return dict(dict.fromkeys(fields), errors={'exception': text}, error=text)


def _check(key, value):
    op, limit, _label = TARGETS[key]
    if value is None:
        return False
    return {'>=': value >= limit, '<=': value <= limit, '<': value < limit}[op]


def run_bench(repeats=3, quick=False, config_dir=None, examples=EXAMPLES, log=None, base=None):
    """
    Run every measurement, of each of `examples` and of the recording; return a JSON-ready dict.

    With `base` (a checkout of arm_ftc), the core's time per step per arm is timed beside it.

    A ROS_DOMAIN_ID the bench cannot use is a ConfigError, raised before any work.
    """
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    domain, domain_from = bench_domain()
    sizes = QUICK if quick else FULL
    if not config_dir:
        from arm_ftc.analysis.report import config_directory  # loads matplotlib: only if needed
        config_dir = config_directory()
    config_dir = Path(config_dir)
    log(f'[bench] node processes on ROS domain {domain} ({domain_from})')
    results = {'quick': quick, 'repeats': repeats, 'sizes': dict(sizes),
               'python': sys.version.split()[0], 'platform': platform.platform(),
               'cpus': os.cpu_count(), 'load_average_start': list(os.getloadavg()),
               'ros_domain_id': domain, 'ros_domain_from': domain_from, 'examples': {}}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='arm_ftc_bench_') as tmp:
        tmp = Path(tmp)
        for example in examples:
            results['examples'][example] = bench_example(
                log, config_dir / f'{example}.yaml', sizes, repeats, tmp / example, domain)
        results.update(bench_recording(log, config_dir / f'{examples[0]}.yaml', sizes, repeats,
                                       tmp, examples[0]))
        log(f'[bench] six joints beside two, core loop and one-process graph ({repeats} x)')
        (tmp / 'urdf').mkdir()
        results['urdf'] = _guarded(log, 'six joints', urdf.measure, config_dir,
                                   sizes['graph_duration'], repeats, tmp / 'urdf')
        log(f"[bench] the core per arm, 2 and 7 joints{', beside ' + str(base) if base else ''}"
            f' ({repeats} x)')
        results['arms'] = _guarded(log, 'core per arm', core_arms.measure, base,
                                   sizes['arms_duration'], repeats, tmp / 'arms', config_dir, log,
                                   sizes['arms_one_child'])
        log(f'[bench] free-running at real_time_factor 1.0, one process'
            f"{' and one node per process' if sizes['realtime_processes'] else ''} "
            f'({repeats} x)')
        results['real_time'] = _guarded(
            log, 'real time', realtime.measure, config_dir / f'{examples[0]}.yaml',
            sizes['realtime_duration'], repeats, tmp / 'realtime',
            free_running_processes(domain) if sizes['realtime_processes'] else None, log)
        log(f'[bench] the MuJoCo plant beside the model plant, two and six joints; the six-joint '
            f'graph beside its core loop, MuJoCo engine ({repeats} x)')
        (tmp / 'mujoco').mkdir()
        results['mujoco'] = _guarded(log, 'mujoco', mujoco_bench.measure, config_dir,
                                     sizes['mujoco_duration'], repeats, tmp / 'mujoco')
    results['wall_s'] = time.perf_counter() - started
    results['load_average_end'] = list(os.getloadavg())
    results['targets'] = target_checks(results)
    return results


def bench_example(log, config_path, sizes, repeats, work, domain):
    """Run the measurements of one example (sections 1, 2, 3, 6 and 7); return its figures."""
    example = config_path.stem
    period = _config(config_path, 1.0)['control_period']
    work.mkdir()
    log(f'[bench] {example}: core loop and one-process graph, in-process and over DDS '
        f'({repeats} x)')
    trio = _guarded(log, f'{example} in process', bench_in_process, config_path,
                    sizes['core_duration'], sizes['graph_duration'], repeats, work)
    core, graph, graph_dds = (trio, trio, trio) if isinstance(trio, dict) else trio
    log(f'[bench] {example}: one node per process ({repeats} x '
        f"{'short + long' if sizes['process_short'] else 'long alone'})")
    processes = _guarded(log, f'{example} processes', bench_processes, config_path,
                         sizes['process_short'], sizes['process_long'], repeats, work, domain)
    log(f"[bench] {example}: the middleware's floor and our nodes without it ({repeats} x)")
    halves = _guarded(log, f'{example} split', bench_step_split, config_path,
                      sizes['floor_steps'], sizes['floor_process_steps'], sizes['graph_duration'],
                      repeats, work, _processes_env(domain, work))
    if halves.get('in_process_steps_per_second') and core.get('steps_per_second'):
        # the one-process graph over DDS can be no faster than its messages plus its math
        halves['ratio_to_core_bound'] = (
            1.0 + core['steps_per_second'] / halves['in_process_steps_per_second'])
    log(f"[bench] {example}: peak memory of {sizes['memory_short']:g} s and "
        f"{sizes['memory_long']:g} s runs")
    memory = _guarded(log, f'{example} memory', bench_memory, config_path,
                      sizes['memory_short'], sizes['memory_long'], work)
    return {'control_period_s': period, 'core': core, 'graph': graph, 'graph_dds': graph_dds,
            'processes': processes, 'split': halves, 'memory': memory}


def bench_recording(log, config_path, sizes, repeats, tmp, source):
    """Time the recorder alone and the report on a long bag (sections 4 and 5)."""
    period_ns = round(_config(config_path, 1.0)['control_period'] * 1e9)
    log(f"[bench] recorder alone: BagWriter and BackgroundBagWriter ({sizes['writer_steps']} "
        f'steps, {repeats} x)')
    template = _guarded(log, 'template run', record_template, config_path,
                        sizes['template_duration'], tmp / 'template')
    if isinstance(template, dict):  # no real messages to write: both figures are missing
        return {'recorder': dict(template, source=source), 'report': dict(template, source=source)}
    template, types = template
    recorder = _guarded(log, 'recorder', bench_writer, template, types, sizes['writer_steps'],
                        period_ns, repeats, tmp)
    steps = math.ceil(sizes['report_messages'] / len(types))
    log(f'[bench] report on a {steps * len(types):,}-message bag')

    def long_bag_report():
        messages = write_long_bag(template, types, tmp / 'template', steps, period_ns,
                                  tmp / 'long_bag')
        bag_bytes = sum(f.stat().st_size for f in (tmp / 'long_bag').glob('*.mcap'))
        return dict(bench_report(tmp / 'long_bag', min(repeats, 3), tmp), messages=messages,
                    steps=steps, bag_bytes=bag_bytes,
                    simulated_duration_s=steps * period_ns / 1e9)
    return {'recorder': dict(recorder, source=source),
            'report': dict(_guarded(log, 'report', long_bag_report), source=source)}


def target_checks(results):
    """Return each target's value, limit and verdict, per example and for the report."""
    checks = []
    for example, r in results['examples'].items():
        for key, value in (('graph_steps_per_second', r['graph'].get('steps_per_second')),
                           ('graph_to_core_time_per_step',
                            r['graph'].get('time_per_step_ratio_to_core')),
                           ('processes_steps_per_second', r['processes'].get('steps_per_second')),
                           ('memory_ratio', r['memory'].get('ratio'))):
            checks.append({'example': example, 'target': key, 'value': value,
                           'limit': f'{TARGETS[key][0]} {TARGETS[key][1]:g}',
                           'pass': _check(key, value)})
    seconds = results['report'].get('seconds')
    checks.append({'example': '', 'target': 'report_seconds', 'value': seconds,
                   'limit': f"< {TARGETS['report_seconds'][1]:g}",
                   'pass': _check('report_seconds', seconds)})
    ratios = results.get('urdf', {}).get('ratios', {})
    for key in ('six_graph_to_six_core', 'six_graph_to_two_graph'):
        checks.append({'example': urdf.SIX_JOINTS, 'target': key, 'value': ratios.get(key),
                       'limit': f'{TARGETS[key][0]} {TARGETS[key][1]:g}',
                       'pass': _check(key, ratios.get(key))})
    arms = results.get('arms', {})
    value = arms.get('head_cpu_chain7_to_chain2')
    checks.append({'example': 'chain7', 'target': 'chain7_to_chain2', 'value': value,
                   'limit': f"<= {TARGETS['chain7_to_chain2'][1]:g}",
                   'pass': _check('chain7_to_chain2', value)})
    if 'base' in arms.get('checkouts', {}):
        for arm in core_arms.CLOSED_FORMS:
            value = arms['arms'][arm].get('cpu_ratio_to_base')
            checks.append({'example': arm, 'target': 'core_to_base', 'value': value,
                           'limit': f"<= {TARGETS['core_to_base'][1]:.3f}",
                           'pass': _check('core_to_base', value)})
    one = results.get('real_time', {}).get('one_process', {})
    shares = [one.get('median_share'), one.get('median_late')]
    value = None if None in shares else max(shares)
    checks.append({'example': Path(results.get('real_time', {}).get('config', '')).stem,
                   'target': 'real_time_skipped', 'value': value,
                   'limit': f"< {TARGETS['real_time_skipped'][1]:g} at load <= 2",
                   'pass': _check('real_time_skipped', value)})
    value = results.get('mujoco', {}).get('ratios', {}).get('mujoco_graph_to_mujoco_core')
    checks.append({'example': MUJOCO_ARM, 'target': 'mujoco_graph_to_mujoco_core',
                   'value': value,
                   'limit': f"<= {TARGETS['mujoco_graph_to_mujoco_core'][1]:g}",
                   'pass': _check('mujoco_graph_to_mujoco_core', value)})
    return checks


# ------------------------------------------------------------------------------------ table
def _num(value, digits=0, unit=''):
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'NO'
    if digits == 0:
        return f'{value:,.0f}{unit}'
    return f'{value:,.{digits}f}{unit}'


def format_table(results):
    """Return the table `arm-ftc bench` prints: every figure, its target and verdict."""
    examples = list(results['examples'])
    ex = results['examples']
    passed = {(c['example'], c['target']): c['pass'] for c in results['targets']}
    rows = []

    def row(label, cells, target=''):
        rows.append([label] + cells + [target])

    def cells(section, key, digits=0, unit='', target=None):
        """Return the figure `key` of `section` for each example, with its verdict."""
        return [_num(ex[e].get(section, {}).get(key), digits, unit)
                + ((' PASS' if passed.get((e, target)) else ' FAIL') if target else '')
                for e in examples]

    def first(text):
        return [text] + [''] * (len(examples) - 1)

    row('core loop (simulate), steps/s', cells('core', 'steps_per_second'))
    row('one-process graph + bag, steps/s',
        cells('graph', 'steps_per_second', target='graph_steps_per_second'), '>= 5,000')
    row('  real-time factor', cells('graph', 'real_time_factor', 2))
    row("  time per step / core loop's",
        cells('graph', 'time_per_step_ratio_to_core', 2, 'x',
              target='graph_to_core_time_per_step'), '<= 2.5x')
    row('one-process graph over DDS + bag, steps/s', cells('graph_dds', 'steps_per_second'),
        '(not a target)')
    row("  time per step / core loop's", cells('graph_dds', 'time_per_step_ratio_to_core', 2, 'x'))
    row('  split: our nodes, no middleware, steps/s', cells('split', 'direct_steps_per_second'))
    row('  split: middleware floor, empty nodes, steps/s',
        cells('split', 'in_process_steps_per_second'))
    row('  split: the two added, steps/s', cells('split', 'added_steps_per_second'))
    row('  lowest reachable over DDS: (floor + core) / core',
        cells('split', 'ratio_to_core_bound', 2, 'x'))
    row('one node per process + bag, steps/s',
        cells('processes', 'steps_per_second', target='processes_steps_per_second'), '>= 1,000')
    row('  real-time factor', cells('processes', 'real_time_factor', 2))
    row('  middleware floor, empty nodes, steps/s', cells('split', 'processes_steps_per_second'))
    row('  start-up + discovery, s', cells('processes', 'start_up_s', 2))
    row('  every step recorded', cells('processes', 'complete'))
    row("  q equals one-process run's", cells('processes', 'placement_independent'))
    sizes = results['sizes']
    row(f"peak RSS, {sizes['memory_short']:g} s sim run, MiB",
        cells('memory', 'short_peak_rss_mib', 1))
    row(f"peak RSS, {sizes['memory_long']:g} s sim run, MiB",
        cells('memory', 'long_peak_rss_mib', 1))
    row('  ratio', cells('memory', 'ratio', 3, target='memory_ratio'), '<= 1.2')
    rec, rep = results['recorder'], results['report']
    row(f"recorder alone ({rec.get('topics', '-')} topics), mcap's Writer in-process, msg/s",
        first(_num(rec.get('messages_per_second'))))
    row("  BackgroundBagWriter, handed over, msg per CPU s of the caller's process",
        first(_num(rec.get('background_handover_messages_per_cpu_second'))))
    row('  BackgroundBagWriter, to the bag closed, msg/s',
        first(_num(rec.get('background_messages_per_second'))))
    row('  writer process start-up, s', first(_num(rec.get('background_start_up_s'), 2)))
    row("  the two bags' bytes equal", first(_num(rec.get('background_same_bytes'))))
    report_verdict = ' PASS' if passed.get(('', 'report_seconds')) else ' FAIL'
    row(f"report on {rep.get('messages') or sizes['report_messages']:,}-message bag, s",
        first(_num(rep.get('seconds'), 2) + report_verdict), '< 10')
    row('  peak RSS, MiB', first(_num(rep.get('peak_rss_mib'), 1)))
    ratios = results.get('urdf', {}).get('ratios', {})
    for key in ('six_graph_to_six_core', 'six_graph_to_two_graph'):
        verdict = ' PASS' if passed.get((urdf.SIX_JOINTS, key)) else ' FAIL'
        row(f'{TARGETS[key][2]} ({urdf.SIX_JOINTS})', first(_num(ratios.get(key), 2) + verdict),
            f'{TARGETS[key][0]} {TARGETS[key][1]:g}')

    arms = results.get('arms', {})
    for arm, figures in arms.get('arms', {}).items():
        base = (f", base {_num(figures.get('base_cpu_us'), 1)} us, new/base "
                f"{_num(figures.get('cpu_ratio_to_base'), 3)}") if 'base_cpu_us' in figures else ''
        row(f'core, {arm}, CPU us per step', first(_num(figures.get('head_cpu_us'), 1) + base))
    value = arms.get('head_cpu_chain7_to_chain2')
    verdict = ' PASS' if passed.get(('chain7', 'chain7_to_chain2')) else ' FAIL'
    row(TARGETS['chain7_to_chain2'][2], first(_num(value, 2) + verdict), '<= 1.5')
    if 'base' in arms.get('checkouts', {}):
        met = all(passed.get((arm, 'core_to_base')) for arm in core_arms.CLOSED_FORMS)
        row(TARGETS['core_to_base'][2] + ', each closed form and PUMA',
            first('PASS' if met else 'FAIL'), '<= 0.333')
    real = results.get('real_time', {})
    for placement in ('one_process', 'processes'):
        if placement != 'one_process' and placement not in real:
            continue  # not measured (--quick)
        section = real.get(placement, {})
        verdict = ''
        if placement == 'one_process':
            key = (Path(real.get('config', '')).stem, 'real_time_skipped')
            verdict = ' PASS' if passed.get(key) else ' FAIL'
        row(f"real_time_factor 1.0, {placement.replace('_', ' ')}: skipped / late, %",
            first(f"{_num(_pct(section.get('median_share')), 2)} / "
                  f"{_num(_pct(section.get('median_late')), 2)} at load <= "
                  f"{_num(section.get('max_load_average'), 1)}{verdict}"),
            '< 1 % (one process, load <= 2)' if placement == 'one_process' else '')

    mujoco = results.get('mujoco', {})
    per_step, mujoco_ratios = mujoco.get('time_per_step_us', {}), mujoco.get('ratios', {})
    for arm in ('two', 'six'):
        row(f'{arm} joints, plant alone, model / MuJoCo engine, us per step',
            first(f"{_num(per_step.get(f'{arm}_plant_model'), 1)} / "
                  f"{_num(per_step.get(f'{arm}_plant_mujoco'), 1)}, ratio "
                  f"{_num(mujoco_ratios.get(f'{arm}_mujoco_plant_to_model_plant'), 2)}"))
    row('six joints, MuJoCo engine, core loop / graph + bag, us per step',
        first(f"{_num(per_step.get('six_core_mujoco'), 1)} / "
              f"{_num(per_step.get('six_graph_mujoco'), 1)}"))
    value = mujoco_ratios.get('mujoco_graph_to_mujoco_core')
    verdict = ' PASS' if passed.get((MUJOCO_ARM, 'mujoco_graph_to_mujoco_core')) else ' FAIL'
    row(f"{TARGETS['mujoco_graph_to_mujoco_core'][2]} ({MUJOCO_ARM})",
        first(_num(value, 2) + verdict), f"<= {TARGETS['mujoco_graph_to_mujoco_core'][1]:g}")

    header = ['figure (median of %d)' % results['repeats']] + examples + ['target']
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]

    def line(cells):
        return '  '.join(c.ljust(w) if i == 0 else c.rjust(w) if i <= len(examples) else c
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    out = [line(header), line(['-' * w for w in widths])] + [line(r) for r in rows]
    la = results['load_average_start']
    out.append('')
    out.append(f"{'quick (smoke test: figures not meaningful), ' if results['quick'] else ''}"
               f"{results['cpus']} CPUs, load average {la[0]:.1f} at start, "
               f"{results['load_average_end'][0]:.1f} at end; {results['wall_s']:.0f} s in all")
    sections = [(f'{e} {name}', ex[e][name]) for e in examples
                for name in ('core', 'graph', 'graph_dds', 'processes', 'split', 'memory')
                if name in ex[e]]
    for what, section in sections + [('recorder', rec), ('report', rep), ('mujoco', mujoco)]:
        out += [f'{what}: {text}' for text in _problems(section)]
    return '\n'.join(out)


def _pct(share):
    return None if share is None else 100 * share


def _problems(section):
    """Return the problems a section noted, as lines (its errors are a dict or a list)."""
    errors = section.get('errors') or {}
    lines = [f'{k}: {v}' for k, v in errors.items()] if isinstance(errors, dict) else list(errors)
    lines += list(section.get('problems') or ())
    if section.get('error') and not lines:
        lines.append(section['error'])
    return list(dict.fromkeys(lines))


def main(json_path='output/bench.json', repeats=3, quick=False, config_dir=None,
         examples=EXAMPLES, base=None):
    """Run the benchmark, print its table and write the figures to `json_path`."""
    results = run_bench(repeats=repeats, quick=quick, config_dir=config_dir, examples=examples,
                        base=base)
    print(format_table(results))
    path = Path(json_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2) + '\n')
    print(f'json: {path}')
    return 0
