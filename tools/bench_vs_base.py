"""
Time this checkout's core beside another's, arm by arm: the ratio to a base commit.

    git worktree add /tmp/base c8ab612
    .venv/bin/python tools/bench_vs_base.py /tmp/base [--duration S] [--repeats N] [--json FILE]

Each run is a child process that imports arm_ftc from one checkout; the two alternate run by
run, the load average is printed with each repeat (arm_ftc.benchmark.core). Never commit the
base worktree; remove it with `git worktree remove /tmp/base`.
"""
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arm_ftc.benchmark.core import main  # noqa: E402  (after the checkout is on the path)

if __name__ == '__main__':
    if len(sys.argv) < 2 or sys.argv[1].startswith('-'):
        print(__doc__.strip(), file=sys.stderr)
        sys.exit(2)
    sys.exit(main(['--base', sys.argv[1], *sys.argv[2:]]))
