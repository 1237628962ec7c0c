"""
Reading YAML as rcl reads a parameter file: its scalar typing, its sections, and its limits.

PyYAML alone types `1e1`, `on` or `0x10` as YAML 1.1 does, not as a node would read them; this
reader types them as rcl does, and turns every way a file can be unusable into one ConfigError.
"""
import math
import os
import re
import stat

from arm_ftc.parameters.schema import ConfigError, MAX_FILE_BYTES, MAX_NESTING
import yaml

_PLAIN = 'tag:arm_ftc,2024:plain'  # an untagged, unquoted scalar: typed by rcl's rules
_STR = 'tag:yaml.org,2002:str'
_TRUE = {'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'}
_FALSE = {'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'}
_SPECIAL = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan, '.inf': math.inf,
            '.Inf': math.inf, '.INF': math.inf, '-.inf': -math.inf, '-.Inf': -math.inf,
            '-.INF': -math.inf}
_INTEGER = re.compile(r'[-+]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')  # strtol, base 0
_DOUBLE = re.compile(r'[-+]?((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf(inity)?|nan)', re.IGNORECASE)


def scalar_value(text):
    """
    Type an unquoted scalar as rcl's parameter parser does (bool, then integer, then double).

    Closer to YAML 1.2 than PyYAML's 1.1: `1e1` is 10.0, `1_000` and `~` are strings.
    """
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    if _INTEGER.fullmatch(text):
        value = int(text, 0) if not re.fullmatch(r'[-+]?0[0-7]+', text) else int(text, 8)
        if -2 ** 63 <= value < 2 ** 63:
            return value
        return float(value)  # strtol overflows, strtod reads it
    if text in _SPECIAL:
        return _SPECIAL[text]
    if _DOUBLE.fullmatch(text):
        value = float(text)
        if math.isinf(value) and 'inf' not in text.lower():
            return text  # strtod overflows: rcl keeps the string
        return value
    return text


class _Loader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,
              yaml.composer.Composer, yaml.constructor.BaseConstructor,
              yaml.resolver.BaseResolver):
    """
    PyYAML's pure-Python loader with the limits a parameter file needs.

    Anchors and aliases are refused where they appear, before anything is expanded (rcl does not
    read them either); nesting is bounded (composing is recursive); a key twice in one mapping is
    refused; scalars are typed as rcl types them (`scalar_value`). Errors are ConfigErrors.
    """

    def __init__(self, text, what):
        yaml.reader.Reader.__init__(self, text)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        yaml.composer.Composer.__init__(self)
        yaml.constructor.BaseConstructor.__init__(self)
        yaml.resolver.BaseResolver.__init__(self)
        self.what, self.depth = what, 0

    def fail(self, mark, problem, remedy=''):
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise ConfigError(f'{self.what} {problem}{where}' + (f': {remedy}' if remedy else ''))

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, 'anchor', None) is not None:
            self.fail(event.start_mark, 'uses a YAML anchor or alias (&name, *name)',
                      'ROS does not read them; write the values out')
        self.depth += 1
        if self.depth > MAX_NESTING:
            self.fail(event.start_mark, f'nests deeper than {MAX_NESTING} levels')
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def resolve(self, kind, value, implicit):
        if kind is yaml.ScalarNode:
            return _PLAIN if implicit[0] else _STR
        return super().resolve(kind, value, implicit)

    def construct_plain(self, node):
        return scalar_value(node.value)

    def construct_other(self, node):
        """Any other tag: rcl reads !!str as a string and ignores the rest."""
        if isinstance(node, yaml.ScalarNode):
            return node.value if node.tag == _STR or node.style else scalar_value(node.value)
        if isinstance(node, yaml.SequenceNode):
            return [self.construct_object(child, deep=True) for child in node.value]
        seen, mapping = {}, {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, (str, int, float, bool)):
                self.fail(key_node.start_mark, 'has a key that is not a name')
            key = str(key)
            if key in seen:
                raise ConfigError(f'{self.what} gives {key!r} twice, at lines {seen[key] + 1} '
                                  f'and {key_node.start_mark.line + 1}: ROS would keep only the '
                                  'last; remove one')
            seen[key] = key_node.start_mark.line
            mapping[key] = self.construct_object(value_node, deep=True)
        return mapping


_Loader.add_constructor(_PLAIN, _Loader.construct_plain)
_Loader.add_constructor(None, _Loader.construct_other)


def parse_yaml(text, what):
    """Parse one YAML document with _Loader's limits; `what` begins every error message."""
    loader = None
    try:
        loader = _Loader(text, what)
        return loader.get_single_data()
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None) or getattr(error, 'context_mark', None)
        problem = getattr(error, 'problem', None) or ''
        if isinstance(error, yaml.reader.ReaderError):
            problem = f'a character YAML does not allow (#x{error.character:x})'
        raise ConfigError(f'{what} is not valid YAML'
                          + (f' at line {mark.line + 1}' if mark is not None else '')
                          + (f': {problem}' if problem else '')) from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path, what='parameter file'):
    """
    Read and parse the YAML file at `path`; every way a file can be unusable is one ConfigError.

    `what` names the file in the message ("parameter file 'x.yaml' is a directory").
    """
    what = f'{what} {str(path)!r}'
    try:  # before open(), which waits forever for the writer of a FIFO
        mode = os.stat(path).st_mode
    except OSError:
        mode = None  # open() says why
    if mode is not None and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        kind = ('a FIFO or pipe' if stat.S_ISFIFO(mode) else 'a socket' if stat.S_ISSOCK(mode)
                else 'a device')
        raise ConfigError(f'{what} is {kind}, not a regular file, and is read more than once '
                          '(a parameter file by each node and by rcl): save it to a file and '
                          'give that')
    try:
        with open(path, 'rb') as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f'{what} does not exist') from None
    except IsADirectoryError:
        raise ConfigError(f'{what} is a directory, not a file') from None
    except PermissionError:
        raise ConfigError(f'{what} cannot be read: permission denied') from None
    except OSError as error:
        raise ConfigError(f'{what} cannot be read: {error.strerror or error}') from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f'{what} is larger than {MAX_FILE_BYTES >> 20} MiB: not a parameter '
                          'file')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as error:
        raise ConfigError(f'{what} is not UTF-8 text (byte {data[error.start]:#04x} at offset '
                          f'{error.start})') from None
    return parse_yaml(text, what)


def file_sections(path):
    """
    Return the sections of a ROS 2 parameter file in file order: [(node key, {name: value})].

    Node keys are as rcl reads them: a node name, `/**` or another wildcard, or a namespace path,
    nested (`arm1: {plant: {ros__parameters: ...}}` is `arm1/plant`) or written out.
    """
    document = read_yaml(path)
    if not isinstance(document, dict):
        raise ConfigError(
            f"parameter file {str(path)!r} must map node names (or '/**') to 'ros__parameters'")
    sections = []

    def walk(key, body):
        if not isinstance(body, dict) or not body:
            raise ConfigError(f'parameter file {str(path)!r}: section {key!r} has no '
                              "'ros__parameters'")
        if 'ros__parameters' not in body:
            for child, child_body in body.items():
                walk(f'{key}/{child}', child_body)
            return
        if len(body) > 1:
            other = next(k for k in body if k != 'ros__parameters')
            raise ConfigError(f'parameter file {str(path)!r}: section {key!r} has {other!r} '
                              "beside 'ros__parameters'")
        values = {}
        for name, value in flatten(body['ros__parameters'] or {}):
            if name in values:
                raise ConfigError(f'parameter file {str(path)!r}: section {key!r} gives '
                                  f'{name!r} twice')
            if isinstance(value, list) and len({type(v) for v in value}) > 1:
                raise ConfigError(f'parameter {name!r} = {value}: ROS 2 needs every element of a '
                                  f'list to have one type (write 1.0, not 1, among floats)')
            values[name] = value
        sections.append((key, values))

    for key, body in document.items():
        walk(str(key), body)
    return sections


def flatten(mapping, prefix=''):
    """Yield (dotted full name, value) of every leaf of a nested mapping."""
    if not isinstance(mapping, dict):
        raise ConfigError(f"'ros__parameters' of {prefix or 'a section'} must map names to "
                          'values')
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from flatten(value, name + '.')
        else:
            yield name, value
