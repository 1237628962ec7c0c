"""
Regenerate the generated sections of README.md, docs/parameters.md and docs/performance.md.

    python tools/update_readme.py

Each section sits between `<!-- generated: NAME -->` and `<!-- end: NAME -->` in the file that
DOCUMENTS lists for it: the topic table and the parameter reference come from the code, the
results from docs/results/report.md (`make reproduce`), the benchmark from docs/bench.json
(`make bench`). test/test_readme.py fails when the code's tables are stale.
"""
import json
from pathlib import Path
import re
import sys

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from arm_ftc.parameters import describe_markdown  # noqa: E402
from arm_ftc.topics import markdown_table  # noqa: E402

RESULTS = ROOT / 'docs' / 'results' / 'report.md'
BENCH = ROOT / 'docs' / 'bench.json'
EXAMPLES = ('example1_proposed', 'example2_proposed')


def results_summary():
    """Return the summary and comparison tables of the last `make reproduce`."""
    if not RESULTS.exists():
        return 'Run `make reproduce` to produce docs/results/report.md.'
    out, keep = [], False
    for line in RESULTS.read_text().splitlines():
        if line.startswith('## '):
            keep = line.startswith(('## Summary', '## Example'))
            if keep:
                out += ['', '#' + line] if out else ['#' + line]
            continue
        if keep and (line.startswith('* ') or line.startswith('|')):
            if line.startswith('* ') and out and not out[-1].startswith('* '):
                out.append('')
            if line.startswith('|') and out and not out[-1].startswith('|'):
                out.append('')
            out.append(line)
    return '\n'.join(out).strip()


def _figure(example, section, key):
    """Return example[section][key], or NaN when that part of the bench was not run."""
    return example.get(section, {}).get(key) or float('nan')


# (label, section of bench.json, key, format) of each row of the bench table.
BENCH_ROWS = (
    ('core closed loop, steps/s', 'core', 'steps_per_second', '{:,.0f}'),
    ('one-process graph with recording, steps/s', 'graph', 'steps_per_second', '{:,.0f}'),
    ('graph time per step / core time per step', 'graph', 'time_per_step_ratio_to_core',
     '{:.2f}'),
    ('one-process graph with every message over DDS (`--transport dds`), steps/s',
     'graph_dds', 'steps_per_second', '{:,.0f}'),
    ('one-process graph over DDS, time per step / core time per step',
     'graph_dds', 'time_per_step_ratio_to_core', '{:.2f}'),
    ('one process, our nodes with no middleware (direct), steps/s',
     'split', 'direct_steps_per_second', '{:,.0f}'),
    ("one process, the middleware's floor (the same messages, empty nodes), steps/s",
     'split', 'in_process_steps_per_second', '{:,.0f}'),
    ('one process, direct and floor added, steps/s',
     'split', 'added_steps_per_second', '{:,.0f}'),
    ("lowest reachable over DDS, time per step / core's: (floor + core) / core",
     'split', 'ratio_to_core_bound', '{:.2f}'),
    ('one node per process, steps/s', 'processes', 'steps_per_second', '{:,.0f}'),
    ("one node per process, the middleware's floor (empty nodes), steps/s",
     'split', 'processes_steps_per_second', '{:,.0f}'),
    ('peak RSS 200 s run / 20 s run', 'memory', 'ratio', '{:.3f}'),
)


def recorder_summary(recorder):
    """
    Return the sentence of the recorder-alone figures.

    A bench.json without the BackgroundBagWriter figures has mcap's Writer's alone.
    """
    if 'background_messages_per_second' not in recorder:
        return f"Recorder alone: {recorder['messages_per_second']:,.0f} messages/s."
    return ("Recorder alone: mcap's Writer in-process "
            f"{recorder['messages_per_second']:,.0f} messages/s; BackgroundBagWriter, which the "
            'recorder writes through, '
            f"{recorder['background_handover_messages_per_cpu_second']:,.0f} messages per CPU "
            "second of the caller's process to hand them over and "
            f"{recorder['background_messages_per_second']:,.0f} messages/s to the bag closed.")


def bench_summary():
    """Return the figures and targets of the last `make bench` as Markdown."""
    if not BENCH.exists():
        return 'Run `make bench` to measure.'
    bench = json.loads(BENCH.read_text())
    examples = [bench['examples'].get(name, {}) for name in EXAMPLES]  # `--example` times one
    lines = ['| figure | example 1 | example 2 |', '| --- | --- | --- |']
    for label, section, key, fmt in BENCH_ROWS:
        cells = ' | '.join(fmt.format(_figure(e, section, key)) for e in examples)
        lines.append(f'| {label} | {cells} |')
    recorder, report = bench['recorder'], bench['report']
    lines += ['', f'{recorder_summary(recorder)} '
              f"`arm-ftc report` on {report['messages']:,} messages: {report['seconds']:.2f} s, "
              f"peak {report['peak_rss_mib']:.0f} MiB. Load average at start "
              f"{bench['load_average_start'][0]:.1f} on {bench['cpus']} cores.", '',
              '| target | example | value | limit | met |', '| --- | --- | --- | --- | --- |']
    for target in bench['targets']:
        met = 'yes' if target['pass'] else '**no**'
        lines.append(f"| {target['target']} | {target['example'] or '-'} | "
                     f"{target['value']:,.2f} | {target['limit']} | {met} |")
    return '\n'.join(lines)


# Which generated sections each file holds, and the function that writes each.
DOCUMENTS = {
    'README.md': {'topics': markdown_table, 'results': results_summary},
    'docs/parameters.md': {'parameters': describe_markdown},
    'docs/performance.md': {'bench': bench_summary},
}


def regenerate(text, sections, where='README.md'):
    """Return text with every section of sections rewritten by its function."""
    for name, make in sections.items():
        pattern = re.compile(
            rf'(<!-- generated: {name} -->\n)(?:.*?\n)?(<!-- end: {name} -->)', re.S)
        if not pattern.search(text):
            raise SystemExit(f'{where} has no generated section {name!r}: add its markers')
        text = pattern.sub(lambda match: f'{match.group(1)}{make()}\n{match.group(2)}', text)
    return text


def main():
    """Rewrite the generated sections of every file in DOCUMENTS."""
    for relative, sections in DOCUMENTS.items():
        path = ROOT / relative
        text = path.read_text()
        updated = regenerate(text, sections, relative)
        if updated != text:
            path.write_text(updated)


if __name__ == '__main__':
    main()
