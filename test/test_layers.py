"""The package's imports run one way, in no circle, and reach into no other module's privates."""
import ast
import configparser
import shutil
import subprocess
import sys

from conftest import ROOT

CONFIG = ROOT / '.importlinter'
PACKAGE = ROOT / 'arm_ftc'
# Top to bottom, as .importlinter declares them: a module imports only from layers below its own.
LAYERS = ['entry', 'cli', 'benchmark | study', 'analysis', 'runner', 'nodes',
          'blocks : messages : parameters : paths : topics : usage : bag', 'core']
LINT = ('import sys; from importlinter.cli import lint_imports_command; '
        'sys.exit(lint_imports_command())')
# The one module that may use rclpy's private API (see its docstring).
RCLPY_PRIVATE = PACKAGE / 'nodes' / 'rclpy_private.py'
MCAP_PRIVATE = PACKAGE / 'bag' / 'mcap_private.py'  # as rclpy_private, for the mcap library
# Public although their names start with an underscore.
PUBLIC_UNDERSCORED = {'os._exit', 'sys._getframe', 'libc._exit'}
NAMEDTUPLE_API = {'_asdict', '_fields', '_make', '_replace'}


def lint_imports(root):
    """Run import-linter on the arm_ftc package under `root`; (exit status, its report)."""
    done = subprocess.run([sys.executable, '-c', LINT, '--config', str(CONFIG), '--no-cache'],
                          cwd=root, env={'PATH': '/usr/bin:/bin', 'PYTHONPATH': str(root)},
                          capture_output=True, text=True, timeout=300)
    return done.returncode, done.stdout + done.stderr


def test_the_contracts_name_every_layer_in_order():
    config = configparser.ConfigParser()
    config.read(CONFIG)
    layers = config['importlinter:contract:layers']
    assert layers['type'] == 'layers' and layers['exhaustive'] == 'True'
    assert layers['containers'].split() == ['arm_ftc']
    assert [line.strip() for line in layers['layers'].strip().splitlines()] == LAYERS
    acyclic = config['importlinter:contract:acyclic']
    assert acyclic['type'] == 'acyclic_siblings' and acyclic['ancestors'].split() == ['arm_ftc']


def test_the_package_keeps_its_layers_and_has_no_import_circle():
    status, report = lint_imports(ROOT)
    assert status == 0, report
    assert 'Contracts: 2 kept, 0 broken.' in report, report


def test_the_check_catches_an_upward_import_and_a_circle(tmp_path):
    """A copy of the package with one upward import and one circle fails both contracts."""
    shutil.copytree(PACKAGE, tmp_path / 'arm_ftc', ignore=shutil.ignore_patterns('__pycache__'))
    signal = tmp_path / 'arm_ftc' / 'core' / 'signal.py'
    signal.write_text(signal.read_text() + '\n\ndef upward():\n    import arm_ftc.runner\n')
    spinning = tmp_path / 'arm_ftc' / 'nodes' / 'spinning.py'
    spinning.write_text(spinning.read_text() + '\nimport arm_ftc.nodes.common  # noqa\n')
    status, report = lint_imports(tmp_path)
    assert status == 1, report
    assert 'Contracts: 0 kept, 2 broken.' in report, report
    assert 'arm_ftc.core.signal -> arm_ftc.runner' in report, report
    assert '.spinning -> .common' in report, report


def _private(name):
    return name.startswith('_') and not (name.startswith('__') and name.endswith('__'))


def private_uses(source):
    """Return the private names `source` takes from other modules and objects: [(line, code)]."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            parts = (node.module or '').split('.')
            if any(_private(p) for p in parts) or any(_private(a.name) for a in node.names):
                found.append(node)
        elif isinstance(node, ast.Import):
            if any(_private(p) for a in node.names for p in a.name.split('.')):
                found.append(node)
        elif isinstance(node, ast.Attribute):
            if node.attr == 'handle':  # an rclpy entity's pybind11 object
                found.append(node)
            elif _private(node.attr) and node.attr not in NAMEDTUPLE_API:
                owner = node.value
                if not (isinstance(owner, ast.Name) and owner.id in ('self', 'cls')) \
                        and ast.unparse(node) not in PUBLIC_UNDERSCORED:
                    found.append(node)
    return sorted((n.lineno, ast.unparse(n)) for n in found)


def test_no_module_uses_a_private_name_of_another():
    """Our own helpers used across modules are public; rclpy's and mcap's private API, one each."""
    found = [f'{path.relative_to(ROOT)}:{line}: {code}'
             for path in sorted(PACKAGE.rglob('*.py')) if path not in (RCLPY_PRIVATE, MCAP_PRIVATE)
             for line, code in private_uses(path.read_text())]
    assert found == []


def test_the_private_name_check_sees_each_kind_of_use():
    source = """
from arm_ftc.parameters import _flatten
from rclpy._rclpy_pybind11 import RCLError
import rclpy._rclpy_pybind11
from arm_ftc.study import table
from .. import __version__
import os
table._cell(1)
publisher.handle.publish_raw(b'')
node._parameter_overrides
self._private, cls._private, row._replace(a=1), os._exit(0), type(self).__name__
"""
    assert [line for line, _ in private_uses(source)] == [2, 3, 4, 8, 9, 10]
