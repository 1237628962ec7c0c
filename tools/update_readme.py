"""Regenerate the README's generated sections (topic table, parameter reference) from the code.

    python tools/update_readme.py

Each section sits between `<!-- generated: NAME -->` and `<!-- end: NAME -->`; test/test_readme.py
fails when one is stale.
"""
from pathlib import Path
import re
import sys

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from arm_ftc.parameters import describe_markdown  # noqa: E402
from arm_ftc.topics import markdown_table  # noqa: E402

RESULTS = ROOT / 'docs' / 'results' / 'report.md'


def results_summary():
    """The summary and the comparison tables of the last `make reproduce` (docs/results)."""
    if not RESULTS.exists():
        return 'Run `make reproduce` to produce docs/results/report.md.'
    lines = RESULTS.read_text().splitlines()
    out, keep = [], False
    for line in lines:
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


BENCH = ROOT / 'docs' / 'bench.json'


def bench_summary():
    """The figures and targets of the last `make bench` (docs/bench.json)."""
    import json
    if not BENCH.exists():
        return 'Run `make bench` to measure.'
    bench = json.loads(BENCH.read_text())
    lines = ['| figure | example 1 | example 2 |', '| --- | --- | --- |']
    examples = [bench['examples'][name] for name in ('example1_proposed', 'example2_proposed')]

    def row(label, get, fmt='{:,.0f}'):
        lines.append(f'| {label} | ' + ' | '.join(fmt.format(get(e)) for e in examples) + ' |')

    row('core closed loop, steps/s', lambda e: e['core']['steps_per_second'])
    row('one-process graph with recording, steps/s', lambda e: e['graph']['steps_per_second'])
    row('graph time per step / core time per step',
        lambda e: e['graph']['time_per_step_ratio_to_core'], '{:.2f}')
    over_dds = lambda e, key: e.get('graph_dds', {}).get(key) or float('nan')
    row('one-process graph with every message over DDS (`--transport dds`), steps/s',
        lambda e: over_dds(e, 'steps_per_second'))
    row('one-process graph over DDS, time per step / core time per step',
        lambda e: over_dds(e, 'time_per_step_ratio_to_core'), '{:.2f}')
    split = lambda e, key: e.get('split', {}).get(key) or float('nan')
    row('one process, our nodes with no middleware (direct), steps/s',
        lambda e: split(e, 'direct_steps_per_second'))
    row("one process, the middleware's floor (the same messages, empty nodes), steps/s",
        lambda e: split(e, 'in_process_steps_per_second'))
    row('one process, direct and floor added, steps/s',
        lambda e: split(e, 'added_steps_per_second'))
    row("lowest reachable over DDS, time per step / core's: (floor + core) / core",
        lambda e: split(e, 'ratio_to_core_bound'), '{:.2f}')
    row('one node per process, steps/s', lambda e: e['processes']['steps_per_second'])
    row("one node per process, the middleware's floor (empty nodes), steps/s",
        lambda e: split(e, 'processes_steps_per_second'))
    row('peak RSS 200 s run / 20 s run', lambda e: e['memory']['ratio'], '{:.3f}')
    recorder, report = bench['recorder'], bench['report']
    lines += ['', f"Recorder alone: {recorder['messages_per_second']:,.0f} messages/s. "
              f"`arm-ftc report` on {report['messages']:,} messages: {report['seconds']:.2f} s, "
              f"peak {report['peak_rss_mib']:.0f} MiB. Load average at start "
              f"{bench['load_average_start'][0]:.1f} on {bench['cpus']} cores.", '',
              '| target | example | value | limit | met |', '| --- | --- | --- | --- | --- |']
    for target in bench['targets']:
        lines.append(f"| {target['target']} | {target['example'] or '-'} | {target['value']:,.2f} | "
                     f"{target['limit']} | {'yes' if target['pass'] else '**no**'} |")
    return '\n'.join(lines)


SECTIONS = {'topics': markdown_table, 'parameters': describe_markdown, 'results': results_summary,
            'bench': bench_summary}


def regenerate(text):
    for name, make in SECTIONS.items():
        pattern = re.compile(rf'(<!-- generated: {name} -->\n).*?(\n<!-- end: {name} -->)', re.S)
        if not pattern.search(text):
            raise SystemExit(f'README has no generated section {name!r}')
        text = pattern.sub(lambda m: m.group(1) + make() + m.group(2), text)
    return text


if __name__ == '__main__':
    readme = ROOT / 'README.md'
    readme.write_text(regenerate(readme.read_text()))
