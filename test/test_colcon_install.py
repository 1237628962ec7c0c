"""
The package as a ROS 2 user gets it: `colcon build` into a workspace, then `ros2 run`.

colcon builds a copy of the package in a temporary workspace with this interpreter (so with the
venv's setuptools), once per session for every worker (conftest.shared). The tests check the
ROS layout (executables in lib/arm_ftc, the ament index marker, share/arm_ftc with package.xml,
configs and launch file), then start the installed executables as separate processes the way
`ros2 run arm_ftc <exe> --ros-args ...` does: the environment the install's setup files would
give (read from colcon's .dsv hooks), the executable found through AMENT_PREFIX_PATH and the
ament index, a ROS domain of the worker's own on localhost.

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
import subprocess
import sys
import types

from conftest import NodeProcesses, ros_domain_id
import pytest
from tools.warm_kernels import copy_kernels
import yaml

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'arm_ftc'
PACKAGE_FILES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'arm_ftc', 'config', 'launch',
                 'urdf')
NODES = ('plant', 'reference', 'command_filter', 'controller')
EXECUTABLES = NODES + ('recorder', 'sim')
CASES = ('proposed', 'baseline_case1', 'baseline_case2', 'baseline_case3')
PAPER_CONFIGS = tuple(f'example{e}_{case}.yaml' for e in (1, 2) for case in CASES)
CONFIG = 'example1_proposed.yaml'
DURATION = 0.2  # s; example 1 runs at h = 1 ms, so 200 steps
RUN_TIMEOUT = 120.0  # s for one run to end, however loaded the machine
# s a node waits for a peer; processes started at once on a loaded machine can be seconds apart
PEER_TIMEOUT = 30.0

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec('colcon_core') is None,
    reason=f'colcon is not installed for {sys.executable} (pip install -r requirements.txt)')


def _setuptools():
    try:
        return 'setuptools ' + metadata.version('setuptools')
    except metadata.PackageNotFoundError:
        return 'no setuptools'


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
    """Do what colcon's local_setup does with one package's .dsv hook lines."""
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
        """Return the environment of a shell that sourced install/setup.sh, on `domain_id`."""
        env = dict(os.environ)
        _apply_dsv(env, self.prefix, self.share / 'package.dsv')
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; rmw warns when both are set
        env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_LOG_DIR=str(self.root / 'ros_log'),
                   PYTHONFAULTHANDLER='1')  # stacks on SIGABRT (conftest.NodeProcesses)
        return env


def resolve_executable(env, package, executable):
    """
    Find an executable as `ros2 run` does.

    The AMENT_PREFIX_PATH entry whose ament index lists the package, then
    <prefix>/lib/<package>/<executable>, which must be an executable file.
    """
    for prefix in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        index = Path(prefix) / 'share/ament_index/resource_index/packages' / package
        if prefix and index.is_file():
            path = Path(prefix) / 'lib' / package / executable
            return path if path.is_file() and os.access(path, os.X_OK) else None
    return None


def _colcon_build(root):
    """Build a copy of the package in the workspace `root`; return colcon's failure, or ''."""
    _copy_package(root / 'src' / PACKAGE)
    env = dict(os.environ, COLCON_HOME=str(root / 'colcon_home'))
    command = [sys.executable, '-m', 'colcon', '--log-base', str(root / 'log'), 'build',
               '--base-paths', 'src', '--build-base', 'build', '--install-base', 'install']
    build = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True, timeout=600)
    if build.returncode == 0:
        # The checkout's compiled kernels (make venv's warm-up), which numba loads for the same
        # sources wherever they are installed: the runs below then compile none of them. The
        # compile itself runs in make venv, from no cache.
        for package in (root / 'install').glob(f'{PACKAGE}/lib/python*/site-packages/{PACKAGE}'):
            copy_kernels(REPO / PACKAGE, package)
        return ''
    return (f'colcon build failed ({_setuptools()}):\n'
            f'{build.stdout[-3000:]}\n{build.stderr[-3000:]}')


@pytest.fixture(scope='session')
def workspace(shared):
    root = shared('colcon_workspace', lambda folder: (str(folder), _colcon_build(folder)))
    folder, failure = root
    assert not failure, failure
    return Workspace(Path(folder))


def _message_counts(bag):
    """Return {topic: messages} from a bag's metadata.yaml ({} without one)."""
    if not (bag / 'metadata.yaml').is_file():
        return {}
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']}


def _params_file(workspace, folder):
    """Write the installed configuration with PEER_TIMEOUT to `folder`; return its path."""
    text = (workspace.config / CONFIG).read_text()
    line = '    duration: 20.0\n'
    assert text.count(line) == 1, text
    path = folder / CONFIG
    path.write_text(text.replace(line, f'{line}    peer_timeout: {PEER_TIMEOUT}\n'))
    return path


def _ros2_run(env, executable, params_file, *parameters):
    path = resolve_executable(env, PACKAGE, executable)
    assert path is not None, f'ros2 run would not find {PACKAGE} {executable}'
    argv = [str(path), '--ros-args', '--params-file', str(params_file),
            '-p', f'duration:={DURATION}']
    for parameter in parameters:
        argv += ['-p', parameter]
    return argv


def run_together(commands, env, folder):
    """
    Start every command at once and wait for all to end; return {name: exit status}.

    Each node exits once it has answered every step (0), on a fault (1: a peer that never
    answered names itself in its stderr after peer_timeout), or on bad parameters (2). One
    still running after RUN_TIMEOUT fails the test with the stacks of its threads.
    """
    with NodeProcesses(commands, env, folder) as processes:
        statuses = processes.wait(timeout=RUN_TIMEOUT, what=f'for a {DURATION} s run')
        return statuses, processes.report()


def test_colcon_installs_the_ros_layout(workspace):
    prefix = workspace.prefix
    for executable in EXECUTABLES:
        path = prefix / 'lib' / PACKAGE / executable
        assert path.is_file() and os.access(path, os.X_OK), (
            f'{path} missing or not executable ({_setuptools()}); '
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
    env = workspace.environment(ros_domain_id())
    site_packages = Path(env['PYTHONPATH'].split(os.pathsep)[0])
    assert site_packages.is_relative_to(workspace.prefix) and (site_packages / PACKAGE).is_dir()
    assert str(workspace.prefix) in env['AMENT_PREFIX_PATH'].split(os.pathsep)
    for executable in EXECUTABLES:
        found = resolve_executable(env, PACKAGE, executable)
        assert found == workspace.prefix / 'lib' / PACKAGE / executable
    # ament_index_python, which ros2 run and get_package_share_directory use, agrees.
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    assert Path(get_package_prefix(PACKAGE)) == workspace.prefix
    assert Path(get_package_share_directory(PACKAGE)) == workspace.share
    # The installed copy is imported, not this checkout (nor a copy in the venv).
    where = subprocess.run([sys.executable, '-c', 'import arm_ftc; print(arm_ftc.__file__)'],
                           env=env, cwd=workspace.root, capture_output=True, text=True,
                           check=True).stdout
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


@pytest.fixture(scope='module')
def placements(workspace, tmp_path_factory):
    """
    Run the installed graph twice: `sim` in one process, then its five nodes in five.

    One run of each, which the tests below read: the five processes are what `ros2 run` and
    the launch file start; a graph without the recorder (wait_for_recorder false) runs over DDS
    in test_urdf_graph.py's late-reader test.
    """
    folder = tmp_path_factory.mktemp('placements')
    env = workspace.environment(ros_domain_id(3))
    params = _params_file(workspace, folder)
    (folder / 'in_process').mkdir()
    (folder / 'processes').mkdir()
    # As `ros2 run arm_ftc sim --duration D --output DIR --ros-args --params-file F` starts it.
    sim_executable = resolve_executable(env, PACKAGE, 'sim')
    sim = subprocess.run([str(sim_executable), '--duration', str(DURATION),
                          '--output', str(folder / 'in_process' / 'bag'),
                          '--ros-args', '--params-file', str(params)],
                         env=env, cwd=folder, capture_output=True, text=True,
                         timeout=RUN_TIMEOUT)
    # As the launch file starts them: every node with wait_for_recorder:=true (which run_graph
    # also passes to every node when it records, so the bags' parameter records agree).
    commands = {name: _ros2_run(env, name, params, 'wait_for_recorder:=true') for name in NODES}
    commands['recorder'] = _ros2_run(env, 'recorder', params, 'wait_for_recorder:=true',
                                     f"recorder.output:={folder / 'processes/bag'}")
    statuses, report = run_together(commands, env, folder)
    return {'sim': sim, 'statuses': statuses, 'report': report,
            'one': folder / 'in_process/bag', 'many': folder / 'processes/bag'}


def test_installed_nodes_run_as_separate_processes(placements):
    """Each node exits 0 only once it has answered every step."""
    many = placements['many']
    assert placements['statuses'] == dict.fromkeys(NODES + ('recorder',), 0), (
        f"{placements['report']}\nmessages recorded: {_message_counts(many)}")
    assert set(_message_counts(many).values()) == {round(DURATION / 0.001)}


def test_placements_give_the_same_bag(placements):
    """The five nodes in five processes record byte for byte the bag of `sim` in one process."""
    sim, one, many = placements['sim'], placements['one'], placements['many']
    assert sim.returncode == 0, sim.stdout + sim.stderr
    assert placements['statuses'] == dict.fromkeys(NODES + ('recorder',), 0), (
        f"{placements['report']}\nmessages recorded: {_message_counts(many)}")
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
    env = workspace.environment(ros_domain_id(4))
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
        'LaunchDescription', 'DeclareLaunchArgument', 'IfCondition', 'UnlessCondition',
        'LaunchConfiguration', 'PythonExpression', 'Node', 'ParameterValue')}
    layout = {'launch': ['LaunchDescription'], 'launch.actions': ['DeclareLaunchArgument'],
              'launch.conditions': ['IfCondition', 'UnlessCondition'],
              'launch.substitutions': ['LaunchConfiguration', 'PythonExpression'],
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
    assert arguments['urdf'] == ''
    params_file = c['LaunchConfiguration']('params_file')
    record = c['LaunchConfiguration']('record')
    urdf = c['LaunchConfiguration']('urdf')
    # Each node twice: from params_file unless urdf:=FILE is given, from the URDF alone if it is.
    all_nodes = [e for e in entities if isinstance(e, c['Node'])]
    by_file = {e.kwargs['executable']: e for e in all_nodes
               if e.kwargs['parameters'][1] == params_file}
    by_urdf = {e.kwargs['executable']: e for e in all_nodes
               if e.kwargs['parameters'][1] != params_file}
    assert len(all_nodes) == 2 * len(set(NODES) | {'recorder'})
    assert set(by_file) == set(by_urdf) == set(NODES) | {'recorder'}
    from arm_ftc.parameters import SCHEMA
    for nodes, first in ((by_file, 2), (by_urdf, 1)):
        for executable, node in nodes.items():
            assert node.kwargs['package'] == PACKAGE
            # a deadline before the first step, which the parameters after it may change
            startup = node.kwargs['parameters'][0]
            assert startup['startup_timeout'] > 0, executable
            overrides = {k: v for p in node.kwargs['parameters'][first:] for k, v in p.items()}
            unknown = (set(overrides) | set(startup)) - set(SCHEMA)
            assert not unknown, f'{executable}: unknown parameters {unknown}'
            assert overrides['wait_for_recorder'] == c['ParameterValue'](record, value_type=bool)
            if nodes is by_urdf:
                assert overrides['model'] == 'urdf'
                assert overrides['urdf.file'] == c['ParameterValue'](urdf, value_type=str)
    for nodes in (by_file, by_urdf):
        recorder = nodes['recorder']
        condition = recorder.kwargs['condition']
        assert isinstance(condition, c['IfCondition'])
        assert record in condition.args[0].args[0] and urdf in condition.args[0].args[0]
        assert any('recorder.output' in p
                   for p in recorder.kwargs['parameters'] if isinstance(p, dict))
    for name in NODES:
        assert isinstance(by_file[name].kwargs['condition'], c['UnlessCondition'])
        assert isinstance(by_urdf[name].kwargs['condition'], c['IfCondition'])
        assert by_file[name].kwargs['condition'].args == by_urdf[name].kwargs['condition'].args
