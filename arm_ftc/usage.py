"""The usage text of each node executable (`plant --help`), from the topic and parameter tables."""
import textwrap

from arm_ftc import topics
from arm_ftc.parameters import NODES, parameters_of

USAGE = ('usage: ros2 run arm_ftc {node} --ros-args --params-file FILE [-p NAME:=VALUE ...] '
         '[-r FROM:=TO ...]')


def _wrapped(text, indent, subsequent=None):
    return textwrap.fill(text, 99, initial_indent=indent,
                         subsequent_indent=indent if subsequent is None else subsequent)


def node_usage(node, doc=''):
    """Return what `node` is, the topics it publishes and reads, and the parameters it reads."""
    summary = (doc or '').strip().splitlines()[0] if (doc or '').strip() else ''
    lines = [USAGE.format(node=node), '']
    if summary:
        lines += [summary, '']
    published = [t for t in topics.TOPICS if t.publisher == node]
    read = topics.TOPICS if node == 'recorder' else [
        t for t in topics.TOPICS if node in t.subscribers]
    for title, chosen in (('publishes', published),
                          ('records' if node == 'recorder' else 'subscribes to', read)):
        if chosen:
            lines.append(f'{title}:')
            lines += [_wrapped(f'{t.name} ({t.type_name}): {t.content}', '  ', '      ')
                      for t in chosen]
            lines.append('')
    lines += [_wrapped(f"parameters, from the sections of FILE that match the node's full name, "
                       f"as rcl matches them: '/**' and '{node}' in the root namespace; under "
                       f"-r __ns:=/arm1, '/arm1/{node}' (or 'arm1: {node}:') and '/**', and a "
                       f"section '{node}' is ignored; then from -p:", '')]
    for parameter in parameters_of(*NODES[node]):
        default = 'required' if parameter.required else f'default {parameter.default!r}'
        rule = f'; {parameter.constraint}' if parameter.constraint else ''
        lines.append(f'  {parameter.name} ({parameter.kind}, {default}{rule})')
        lines.append(_wrapped(parameter.description, '      '))
    return '\n'.join(lines)
