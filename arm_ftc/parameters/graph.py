"""
What each node of the graph reads: ROS arguments, parameter files and -p rules merged as rcl does.

`GraphParameters` merges them per node key and refuses what would go wrong quietly in ROS;
`load_config`, the one loader of every entry point, reads a parameter file through it.
"""
import difflib
import math
from pathlib import Path
import re

from arm_ftc.parameters.rcl_yaml import file_sections, parse_yaml
from arm_ftc.parameters.schema import (
    ConfigError,
    NODES,
    parameters_of,
    readers_of,
    ROS_OWNED_PREFIXES,
    SCHEMA,
)
from arm_ftc.parameters.validation import (
    check_known,
    coerce,
    make_run_model,
    resolve,
    SCALAR_KINDS,
)

_FLAGS_WITH_ARGUMENT = ('-e', '--enclave', '--log-level', '--log-config-file',
                        '--log-file-name')


# Parameters that name a file: a relative path in a parameter file is from the file's folder.
FILE_PARAMETERS = ('urdf.file',)


def from_folder(name, value, params_file):
    """
    Return a relative file path `value` of a parameter file as the path from the file's folder.

    Only when something is there: otherwise the value stays as written, and find_package_file
    looks it up in the package's share directory (the shipped files' urdf/puma560.urdf).
    """
    if name not in FILE_PARAMETERS or not isinstance(value, str) or not value or \
            '://' in value or Path(value).expanduser().is_absolute():
        return value
    there = Path(params_file).parent / value
    return str(there.absolute()) if there.exists() else value


def ros_arguments(argv):
    """Return the ROS arguments of a command line: what is inside `--ros-args ... [--]`."""
    return split_ros_arguments(argv)[1]


def split_ros_arguments(argv):
    """Return (the arguments of the program, its ROS arguments) of a command line."""
    program, ros, inside = [], [], False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        else:
            (ros if inside else program).append(arg)
    return program, ros


# rcl keeps one value per parameter and node key in a variant that a later value of another type
# does not clear; rclpy reads the first field set, in this order. So a later value is kept only
# if its type comes first here (an integer replaces a double; a string does not).
_RCL_TYPES = ('bool', 'integer', 'double', 'string', 'bool array', 'integer array',
              'double array', 'string array')


def _rcl_type(value):
    """Return the index in _RCL_TYPES of how rcl stores `value`, or None for an empty list."""
    scalar = {bool: 0, int: 1, float: 2, str: 3}
    if isinstance(value, list):
        return 4 + scalar[type(value[0])] if value and type(value[0]) in scalar else None
    return scalar.get(type(value))


def _key_pattern(key):
    """Compile rcl's node key (wildcards `/**` and `/*`) into a regular expression."""
    key = key if key.startswith('/') else '/' + key
    parts = re.split(r'(/\*\*|/\*)', key)
    pattern = ''.join({'/**': r'(/\w+)*', '/*': r'/\w+'}.get(p, re.escape(p)) for p in parts)
    return re.compile(pattern)


def same_value(a, b):
    """Return whether two parameter values are the same (1 and 1.0 are; lists element-wise)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        a, b = list(a or []), list(b or [])
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


OVERRIDDEN = 'the command line'  # the origin of GraphParameters' overrides


class GraphParameters:
    """
    The parameters each node of the graph reads, from ROS arguments and explicit overrides.

    `arguments` are ROS arguments (`--params-file F`, `-p [node:]name:=value`, `-r` remaps of
    `__ns` and `__node`), merged in rcl's way: every section and rule goes into an entry per node
    key, kept in the order keys first appear, a later value replacing an earlier one; a node
    reads, in that order, every entry whose key matches its fully qualified name. `overrides`
    ({name: value}) then apply to every node, as a Node's `parameter_overrides` do.

    Construction checks what would otherwise go wrong quietly and raises ConfigError: a section
    for no node of the graph, an unknown parameter, a parameter set only for nodes that do not
    read it, a `-p` rule that a node's own section overrides, and nodes that would disagree on
    a parameter they share.
    """

    def __init__(self, arguments=(), overrides=None):
        self.entries = {}  # node key -> {name: (value, origin)}
        self.rules = []    # (key, name, value, origin, value text) of each -p rule
        self.files = []    # the --params-file paths, in order
        self.kept = {}     # (key, name) -> (value rcl keeps, its origin, the origin it ignores)
        namespace, renamed = {}, {}
        arguments = list(arguments)
        i = 0
        while i < len(arguments):
            flag = arguments[i]
            given = arguments[i + 1] if i + 1 < len(arguments) else None
            if flag == '--params-file' and given is not None:
                self.files.append(given)
                for key, values in file_sections(given):
                    origin = f'section {key!r} of {given!r}'
                    self._enter(key, {n: (from_folder(n, v, given), origin)
                                      for n, v in values.items()})
            elif flag in ('-p', '--param') and given is not None:
                key, name, value = self._parse_rule(given)
                origin = f'-p {given}'
                self._enter(key, {name: (value, origin)})
                self.rules.append((key, name, value, origin, given.partition(':=')[2]))
            elif flag in ('-r', '--remap') and given is not None:
                target, _, to = given.partition(':=')
                node, _, source = target.rpartition(':')
                if source == '__ns':
                    if not re.fullmatch(r'/?(\w+/?)*', to):
                        raise ConfigError(f'{flag} {given}: a namespace is /NAME[/NAME ...], of '
                                          'letters, digits and _')
                    namespace[node or '*'] = '/' + to.strip('/')
                elif source in ('__node', '__name'):
                    if not re.fullmatch(r'\w+', to):
                        raise ConfigError(f'{flag} {given}: a node name is letters, digits and _')
                    renamed[node or '*'] = to
            elif flag not in _FLAGS_WITH_ARGUMENT:
                i -= 1  # a flag without an argument (rcl checks it)
            i += 2
        self.overrides = dict(overrides or {})
        self.fqn = {}
        for node in NODES:
            name = renamed.get(node, renamed.get('*', node))
            ns = namespace.get(node, namespace.get('*', '/'))
            self.fqn[node] = ns.rstrip('/') + '/' + name
        self.names = {self.fqn[node].rsplit('/', 1)[1]: node for node in NODES}
        self.views, self.origins = {}, {}
        for node in NODES:
            view, origin = {}, {}
            for key, values in self.entries.items():
                if _key_pattern(key).fullmatch(self.fqn[node]):
                    for name, (value, where) in values.items():
                        view[name], origin[name] = value, where
            for name, value in self.overrides.items():
                view[name], origin[name] = value, OVERRIDDEN
            self.views[node], self.origins[node] = view, origin
        self._check()

    @staticmethod
    def _parse_rule(rule):
        target, separator, text = rule.partition(':=')
        node, _, name = target.rpartition(':')
        if not separator or not name:
            raise ConfigError(f'-p {rule}: a parameter rule is NAME:=VALUE or NODE:NAME:=VALUE')
        value = parse_yaml(text, f'-p {rule}:') if text else ''
        return node or '/**', name, value

    def _enter(self, key, values):
        entry = self.entries.setdefault(key, {})
        for name, (value, where) in values.items():
            if name in entry:
                old, old_where = entry[name]
                kinds = _rcl_type(old), _rcl_type(value)
                if None not in kinds and kinds[0] < kinds[1] and not same_value(old, value):
                    self.kept[key, name] = (old, old_where, where)
                else:
                    self.kept.pop((key, name), None)
            entry[name] = (value, where)

    def _matched(self, key):
        pattern = _key_pattern(key)
        return [node for node in NODES if pattern.fullmatch(self.fqn[node])]

    def _check(self):
        for key, values in self.entries.items():
            leaf = key.rstrip('/').rsplit('/', 1)[-1]
            if leaf not in ('*', '**') and leaf not in self.names:
                where = next(iter(values.values()))[1] if values else f'section {key!r}'
                close = difflib.get_close_matches(leaf, self.names, n=1)
                hint = f'; did you mean {close[0]!r}?' if close else ''
                raise ConfigError(f'{where} is for no node of the graph '
                                  f"({', '.join(self.names)}){hint}")
            for name, (value, where) in values.items():
                check_known(name)
                if name == 'use_sim_time' and not isinstance(value, bool):
                    raise ConfigError(f'parameter {name!r} = {value!r} ({where}): must be true '
                                      'or false (rclpy declares it a bool)')
                if name.startswith(ROS_OWNED_PREFIXES):
                    continue
                matched = self._matched(key)
                readers = readers_of(name)
                if matched and not set(matched) & set(readers):
                    raise ConfigError(
                        f'{name} is set for node {matched[0]!r} ({where}) but the '
                        f"{' and the '.join(readers)} read{'s' if len(readers) == 1 else ''} "
                        f"it: move it to section {readers[0]!r} or '/**'")
        for name in self.overrides:
            check_known(name)
        for index, (key, name, value, where, text) in enumerate(self.rules):
            later = {rule[3] for rule in self.rules[index + 1:] if rule[1] == name}
            for node in self._matched(key):
                seen = self.origins[node].get(name)
                if node not in readers_of(name) or seen == where or seen in later \
                        or same_value(self.views[node][name], value):
                    continue  # a later -p of the name wins, as in rcl (the last rule applies)
                parameter = SCHEMA.get(name)
                if parameter is not None and parameter.kind in SCALAR_KINDS:
                    coerce(parameter, value, None)  # a value that is wrong anyway says so first
                if seen == OVERRIDDEN:
                    raise ConfigError(f'{where} conflicts with {seen}, which sets {name} = '
                                      f'{self.views[node][name]!r}: give one of them')
                raise ConfigError(f'{where} does not reach node {node!r}: {seen} overrides '
                                  f'it there; write -p {node}:{name}:={text} instead')
        for name in SCHEMA:
            readers = readers_of(name)
            seen = [(node, self.views[node][name]) for node in readers if name in self.views[node]]
            unset = [node for node in readers if name not in self.views[node]]
            if not seen:
                continue
            (first, value), origin = seen[0], self.origins[seen[0][0]][name]
            if unset and SCHEMA[name].required:
                raise ConfigError(f'{name} is set for node {first!r} ({origin}) but not for node '
                                  f'{unset[0]!r}, which reads it too: set it in '
                                  f"'/**' or in both nodes' sections")
            for node, other in seen[1:] + [(n, SCHEMA[name].default) for n in unset]:
                if not same_value(other, value):
                    where = self.origins[node].get(name, 'its default')
                    raise ConfigError(f'parameter {name!r} is {value!r} for node {first!r} '
                                      f'({origin}) but {other!r} for node {node!r} ({where}): '
                                      'the nodes must agree on it')

    def view(self, node):
        """Return {name: value} of what `node` reads (its sections, `/**`, the overrides)."""
        return dict(self.views[node])

    def given(self):
        """Return {name: value} of the graph: each parameter as the nodes that read it see it."""
        out = {}
        for node in NODES:
            for name, value in self.views[node].items():
                if name not in SCHEMA or node in readers_of(name):
                    out.setdefault(name, value)
        return out

    def config(self, node=None):
        """
        Return the resolved Config of `node`, or of the whole graph (node None).

        The whole graph's is checked node by node first, so that its errors are the nodes'.
        """
        if node is None:
            for each in NODES:
                self.config(each)
            return resolve(self.given(), model=self._model())
        view = self.views[node]
        for parameter in parameters_of(*NODES[node]):
            if parameter.required and parameter.name not in view:
                self._explain_missing(node, parameter.name)
        config = resolve(view, NODES[node], self._model())
        config.warnings.extend(self.unmatched(node))
        for (key, name), (old, old_where, where) in self.kept.items():
            if self.origins[node].get(name) == where and name in config:
                new = self.views[node][name]
                raise ConfigError(
                    f'{where} does not replace {name} = {old!r} of {old_where} for rcl, which '
                    f'keeps the earlier {_RCL_TYPES[_rcl_type(old)]} over a later '
                    f'{_RCL_TYPES[_rcl_type(new)]}: write both as {_RCL_TYPES[_rcl_type(new)]}s')
        return config

    def unmatched(self, node):
        """
        Return a warning for each section (or -p rule) for `node`'s name that misses the node.

        rcl matches a section against the node's full name: under -r __ns:=/arm1 the controller
        is /arm1/controller, so a section 'controller' (of the root namespace) is not read.
        """
        warnings = []
        for key, values in self.entries.items():
            leaf = key.rstrip('/').rsplit('/', 1)[-1]
            if self.names.get(leaf) == node and not _key_pattern(key).fullmatch(self.fqn[node]):
                where = next(iter(values.values()))[1] if values else f'section {key!r}'
                warnings.append(f'{where} is not read: it matches no node of this run, whose '
                                f'{node} is {self.fqn[node]} (rcl matches sections against the '
                                f"full name: write {self._section_of(node)!r} or '/**')")
        return warnings

    def _model(self):
        """Build the arm model once: every node reads the run parameters that name it alike."""
        if not hasattr(self, '_built_model'):
            self._built_model = make_run_model(self.given())
        return self._built_model

    def _explain_missing(self, node, name):
        for key, values in self.entries.items():
            if name in values:
                raise ConfigError(
                    f'{name} is required by node {node!r}, but only {values[name][1]} sets it, '
                    f'which does not match {self.fqn[node]}: set it in section '
                    f"{self._section_of(node)!r} or '/**'")

    def _section_of(self, node):
        """Return the section key that names `node` alone: its name, or its full name."""
        return self.fqn[node] if self.fqn[node].count('/') > 1 else self.fqn[node][1:]


def load_config(path, overrides=None, sections=None):
    """
    Read and check the parameter file at `path` as the whole graph reads it; return its Config.

    `overrides` ({name: value}) replace what the file sets, for every node. With `sections`,
    only their parameters (and the shared ones) are returned. This is the one loader of the
    command line, the runner, the nodes and the ROS-free loop.
    """
    graph = GraphParameters(['--params-file', str(path)], overrides)
    config = graph.config()
    return config if sections is None else resolve(graph.given(), sections)


def load_parameter_file(path):
    """
    Read a ROS 2 parameter YAML file into {full name: value}, as the graph's nodes read it.

    Sections for `/**` and for node names are merged as each node would read them; a parameter
    that two nodes would read with different values is an error, since they would then disagree
    about the run. Only the checks of the file itself are made, not the parameters' rules.
    """
    return GraphParameters(['--params-file', str(path)]).given()
