"""The package as a ROS 2 user gets it: `colcon build` into a workspace, then `ros2 run`.

colcon builds a copy of the package in a temporary workspace with this interpreter (so with the
venv's setuptools). The test checks the ROS layout (executables in lib/arm_ftc, the ament index
marker, share/arm_ftc with package.xml, configs and launch file), then starts the installed
executables as separate processes the way `ros2 run arm_ftc <exe> --ros-args ...` does: the
environment the install's setup files would give (read from colcon's .dsv hooks), the executable
found through AMENT_PREFIX_PATH and the ament index, a ROS domain of its own on localhost.

There is no ros2 CLI, launch or rosbag2 here; the launch file is checked by compiling it and by
running its generate_launch_description() against stand-ins for launch and launch_ros.
"""
from importlib import metadata
import importlib.util
import os
from pathlib import Path
import py_compile
import re
import runpy
import shutil
import signal
import subprocess
import sys
import time
import types

import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'arm_ftc'
PACKAGE_FILES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'arm_ftc', 'config', 'launch',
                 'urdf')
NODES = ('plant', 'reference', 'command_filter', 'controller')
EXECUTABLES = NODES + ('recorder', 'sim')
PAPER_CONFIGS = tuple(f'example{e}_{case}.yaml' for e in (1, 2)
                      for case in ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3'))
CONFIG = 'example1_proposed.yaml'
DURATION = 0.5  # s; example 1 runs at h = 1 ms, so 500 steps
RUN_TIMEOUT = 30.0  # s for one multi-process run; a healthy one takes about 4 s
STRAGGLER = 10.0  # s a node may outlive the first node of its run to end

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec('colcon_core') is None,
    reason=f'colcon is not installed for {sys.executable} (pip install -r requirements.txt)')


def _setuptools():
    try:
        return 'setuptools ' + metadata.version('setuptools')
    except metadata.PackageNotFoundError:
        return 'no setuptools'


def _domain_id(offset):
    """A ROS domain for this test process only (1..100; localhost discovery, so ports suffice)."""
    return 1 + (os.getpid() * 3 + offset) % 100


def _copy_package(destination):
    destination.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info')
    for name in PACKAGE_FILES:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, destination / name, ignore=ignore)
        elif source.exists():
            shutil.copy2(source, destination / name)


def _apply_dsv(env, prefix, dsv):
    """What colcon's local_setup does with one package's .dsv hook lines."""
    for line in dsv.read_text().splitlines():
        if not line.strip():
            continue
        kind, _, rest = line.partition(';')
        if kind == 'source':
            if rest.endswith('.dsv'):
                _apply_dsv(env, prefix, prefix / rest)
            continue  # the .sh/.ps1 twins of the .dsv hooks
        name, _, value = rest.partition(';')
        path = str(prefix / value) if value else str(prefix)
        parts = [p for p in env.get(name, '').split(os.pathsep) if p]
        if kind in ('prepend-non-duplicate', 'prepend-non-duplicate-if-exists'):
            if kind.endswith('if-exists') and not os.path.exists(path):
                continue
            env[name] = os.pathsep.join([path] + [p for p in parts if p != path])
        elif kind == 'append-non-duplicate':
            env[name] = os.pathsep.join([p for p in parts if p != path] + [path])
        elif kind == 'set':
            env[name] = value
        elif kind == 'set-if-unset':
            env.setdefault(name, value)
        else:
            raise AssertionError(f'unknown colcon hook line in {dsv}: {line!r}')


class Workspace:
    def __init__(self, root):
        self.root = root
        self.install = root / 'install'
        self.prefix = self.install / PACKAGE
        self.share = self.prefix / 'share' / PACKAGE
        self.config = self.share / 'config'

    def environment(self, domain_id):
        """The environment of a shell that sourced install/setup.sh, on a domain of its own."""
        env = dict(os.environ)
        _apply_dsv(env, self.prefix, self.share / 'package.dsv')
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; rmw warns when both are set
        env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_LOG_DIR=str(self.root / 'ros_log'))
        return env


def resolve_executable(env, package, executable):
    """`ros2 run`'s lookup: the AMENT_PREFIX_PATH entry whose ament index lists the package,
    then <prefix>/lib/<package>/<executable>, which must be an executable file."""
    for prefix in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (Path(prefix) / 'share/ament_index/resource_index/packages' / \
                       package).is_file():
            path = Path(prefix) / 'lib' / package / executable
            return path if path.is_file() and os.access(path, os.X_OK) else None
    return None


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    root = tmp_path_factory.mktemp('ws')
    _copy_package(root / 'src' / PACKAGE)
    env = dict(os.environ, COLCON_HOME=str(root / 'colcon_home'))
    command = [sys.executable, '-m', 'colcon', '--log-base', str(root / 'log'), 'build',
               '--base-paths', 'src', '--build-base', 'build', '--install-base', 'install']
    build = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, (f'colcon build failed ({_setuptools()}):\n'
                                   f'{build.stdout[-3000:]}\n{build.stderr[-3000:]}')
    return Workspace(root)


def run_together(commands, env, cwd, timeout=RUN_TIMEOUT):
    """Start every command at once; {name: (exit status or None on timeout, stderr)}."""
    processes = {}
    for name, argv in commands.items():
        err = open(cwd / f'{name}.stderr', 'w+')
        processes[name] = (subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                                            stderr=err, start_new_session=True), err)
    # The nodes of a run end within about a second of each other; one still running
    # STRAGGLER s after the first ended waits for a message that will never come.
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(p.poll() is None for p, _ in processes.values()):
        if deadline - time.monotonic() > STRAGGLER and any(p.poll() is not None for p, _ in processes.values()):
            deadline = time.monotonic() + STRAGGLER
        time.sleep(0.05)
    results = {}
    for name, (process, err) in processes.items():
        status = process.poll()
        if status is None:  # SIGINT first, so a recorder closes its bag
            process.send_signal(signal.SIGINT)
            try:
                process.wait(5)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        err.seek(0)
        results[name] = (status, err.read())
        err.close()
    return results


def _report(results):
    return '\n'.join(f"--- {name}: exit {'TIMEOUT' if status is None else status}\n"
                     + '\n'.join(stderr.strip().splitlines()[-6:])
                     for name, (status, stderr) in results.items())


def _message_counts(bag):
    """{topic: messages} from a bag's metadata.yaml ({} without one)."""
    if not (bag / 'metadata.yaml').is_file():
        return {}
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
        for t in info['topics_with_message_count']}


def _ros2_run(env, executable, params_file, *parameters):
    path = resolve_executable(env, PACKAGE, executable)
    assert path is not None, f'ros2 run would not find {PACKAGE} {executable}'
    argv = [
    str(path),
    '--ros-args',
    '--params-file',
    str(params_file),
    '-p',
     f'duration:={DURATION}']
    for parameter in parameters:
        argv += ['-p', parameter]
    return argv


def test_colcon_installs_the_ros_layout(workspace):
    prefix = workspace.prefix
    for executable in EXECUTABLES:
        path = prefix / 'lib' / PACKAGE / executable
        assert path.is_file() and os.access(path, os.X_OK), (
            f"{path} missing or not executable ({_setuptools()}); "
            f"in bin/: {sorted(p.name for p in (prefix / 'bin').glob('*'))}")
    assert not (prefix / 'bin').exists(), 'console scripts also installed to bin/'
    assert (prefix / 'share/ament_index/resource_index/packages' / PACKAGE).is_file()
    assert (workspace.share / 'package.xml').read_bytes() == (REPO / 'package.xml').read_bytes()
    installed = {p.name for p in workspace.config.glob('*.yaml')}
    assert set(PAPER_CONFIGS) <= installed, f'configs missing: {set(PAPER_CONFIGS) - installed}'
    assert (workspace.share / 'launch' / 'arm_ftc.launch.py').is_file()
    assert {p.name for p in (workspace.share / 'urdf').glob('*.urdf')} == {
        p.name for p in (REPO / 'urdf').glob('*.urdf')}


def test_setup_environment_finds_the_installed_package(workspace, monkeypatch):
    env = workspace.environment(_domain_id(0))
    site_packages = Path(env['PYTHONPATH'].split(os.pathsep)[0])
    assert site_packages.is_relative_to(workspace.prefix) and (site_packages / PACKAGE).is_dir()
    assert str(workspace.prefix) in env['AMENT_PREFIX_PATH'].split(os.pathsep)
    for executable in EXECUTABLES:
        assert resolve_executable(
    env, PACKAGE, executable) == workspace.prefix / 'lib' / PACKAGE / executable
    # ament_index_python, which ros2 run and get_package_share_directory use, agrees.
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    assert Path(get_package_prefix(PACKAGE)) == workspace.prefix
    assert Path(get_package_share_directory(PACKAGE)) == workspace.share
    # The installed copy is imported, not this checkout (nor a copy in the venv).
    where = subprocess.run([sys.executable, '-c', 'import arm_ftc; print(arm_ftc.__file__)'], env=env,
                           cwd=workspace.root, capture_output=True, text=True, check=True).stdout
    assert Path(where.strip()).is_relative_to(site_packages)


def test_sourcing_setup_bash_finds_the_package(workspace):
    """The README's `source install/setup.bash` (colcon-bash) puts arm_ftc on the ament path."""
    setup = workspace.install / 'setup.bash'
    assert setup.is_file(), f'no {setup}: colcon-bash missing (pip install -r requirements.txt)'
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH')}
    shell = subprocess.run(['bash', '-c', f'source {setup} && echo "$AMENT_PREFIX_PATH"'],
                           env=env, capture_output=True, text=True, timeout=60)
    assert shell.returncode == 0, shell.stderr
    assert str(workspace.prefix) in shell.stdout.strip().split(os.pathsep), shell.stdout


def test_installed_nodes_run_as_separate_processes(workspace):
    env = workspace.environment(_domain_id(1))
    params = workspace.config / CONFIG
    commands = {name: _ros2_run(env, name, params) for name in NODES}
    results = run_together(commands, env, workspace.root)
    # Each node exits 0 only once it has answered every step (1 on a fault, such as a peer
    # that never answered, 2 on bad parameters).
    assert all(status == 0 for status, _ in results.values()), _report(results)


def test_placements_give_the_same_bag(workspace, tmp_path):
    """The five nodes in five processes record byte for byte the bag of `sim` in one process."""
    env = workspace.environment(_domain_id(2))
    params = workspace.config / CONFIG
    (tmp_path / 'in_process').mkdir()
    (tmp_path / 'processes').mkdir()
    # As `ros2 run arm_ftc sim --duration D --output DIR --ros-args --params-file F` would start
    # it.
    sim = subprocess.run([str(resolve_executable(env, PACKAGE, 'sim')), '--duration', str(DURATION),
                          '--output', str(tmp_path / 'in_process/bag'), '--ros-args', '--params-file', str(params)],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert sim.returncode == 0, sim.stdout + sim.stderr
    # As the launch file starts them: every node with wait_for_recorder:=true (which run_graph
    # also passes to every node when it records, so the bags' parameter records agree).
    commands = {name: _ros2_run(env, name, params, 'wait_for_recorder:=true') for name in NODES}
    commands['recorder'] = _ros2_run(env, 'recorder', params, 'wait_for_recorder:=true',
                                     f"recorder.output:={tmp_path / 'processes/bag'}")
    results = run_together(commands, env, tmp_path)
    one, many = tmp_path / 'in_process/bag', tmp_path / 'processes/bag'
    assert all(status == 0 for status, _ in results.values()), (
        f'{_report(results)}\nmessages recorded: {_message_counts(many)}')
    assert _message_counts(one) == _message_counts(many)
    assert set(_message_counts(one).values()) == {round(DURATION / 0.001)}
    assert (one / 'metadata.yaml').read_text() == (many / 'metadata.yaml').read_text()
    files = sorted(p.name for p in one.glob('*.mcap'))
    assert files and files == sorted(p.name for p in many.glob('*.mcap'))
    for name in files:
        assert (one / name).read_bytes() == (many / name).read_bytes(), name


def test_installed_node_rejects_a_bad_parameter_file(workspace, tmp_path):
    text = (workspace.config / CONFIG).read_text()
    bad_text, replaced = re.subn(r'(gamma_numerator:\s*)3\b', r'\g<1>4', text)
    assert replaced == 1
    bad = tmp_path / 'bad.yaml'
    bad.write_text(bad_text)
    env = workspace.environment(_domain_id(3))
    run = subprocess.run(_ros2_run(env, 'controller', bad), env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=RUN_TIMEOUT)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and 'controller.gamma_numerator' in lines[0], run.stderr


class _StandIn:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs

    def __eq__(self, other):
        return type(self) is type(other) and (self.args, self.kwargs) == (other.args, other.kwargs)

    def __repr__(self):
        return f'{type(self).__name__}{self.args}{self.kwargs}'


def _stand_in_modules():
    classes = {name: type(name, (_StandIn,), {}) for name in (
        'LaunchDescription', 'DeclareLaunchArgument', 'IfCondition', 'LaunchConfiguration', 'Node',
        'ParameterValue')}
    layout = {'launch': ['LaunchDescription'], 'launch.actions': ['DeclareLaunchArgument'],
              'launch.conditions': ['IfCondition'], 'launch.substitutions': ['LaunchConfiguration'],
              'launch_ros': [], 'launch_ros.actions': ['Node'],
              'launch_ros.parameter_descriptions': ['ParameterValue']}
    modules = {}
    for module, names in layout.items():
        modules[module] = types.ModuleType(module)
        for name in names:
            setattr(modules[module], name, classes[name])
    return modules, classes


def test_launch_file_is_installed_and_starts_the_graph(workspace, tmp_path, monkeypatch):
    launch_file = workspace.share / 'launch' / 'arm_ftc.launch.py'
    py_compile.compile(str(launch_file), cfile=str(tmp_path / 'launch.pyc'), doraise=True)

    # generate_launch_description() against stand-ins recording what it builds.
    modules, c = _stand_in_modules()
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setenv('AMENT_PREFIX_PATH', workspace.environment(0)['AMENT_PREFIX_PATH'])
    description = runpy.run_path(str(launch_file))['generate_launch_description']()
    entities = description.args[0]
    arguments = {e.args[0]: e.kwargs['default_value']
        for e in entities if isinstance(e, c['DeclareLaunchArgument'])}
    assert arguments['params_file'] == str(workspace.config / CONFIG)
    assert arguments['record'] == 'true' and arguments['output_dir']
    nodes = {e.kwargs['executable']: e for e in entities if isinstance(e, c['Node'])}
    assert set(nodes) == set(NODES) | {'recorder'}
    params_file, record = c['LaunchConfiguration'](
        'params_file'), c['LaunchConfiguration']('record')
    from arm_ftc.parameters import SCHEMA
    for executable, node in nodes.items():
        assert node.kwargs['package'] == PACKAGE
        parameters = node.kwargs['parameters']
        assert parameters[0] == params_file, executable
        overrides = {k: v for p in parameters[1:] for k, v in p.items()}
        assert set(overrides) <= set(
            SCHEMA), f'{executable}: unknown parameters {set(overrides) - set(SCHEMA)}'
        assert overrides['wait_for_recorder'] == c['ParameterValue'](record, value_type=bool)
    recorder = nodes['recorder']
    assert recorder.kwargs['condition'] == c['IfCondition'](record)
    assert any(
        'recorder.output' in p for p in recorder.kwargs['parameters'][1:] if isinstance(p, dict))
    assert all('condition' not in nodes[name].kwargs for name in NODES)
