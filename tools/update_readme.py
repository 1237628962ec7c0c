"""Regenerate the README's generated sections (topic table, parameter reference) from the code.

    python tools/update_readme.py

Each section sits between `<!-- generated: NAME -->` and `<!-- end: NAME -->`; test/test_readme.py
fails when one is stale.
"""
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from arm_ftc.parameters import describe_markdown  # noqa: E402
from arm_ftc.topics import markdown_table  # noqa: E402

RESULTS = ROOT / "docs" / "results" / "report.md"


def results_summary():
    """The summary and the comparison tables of the last `make reproduce` (docs/results)."""
    if not RESULTS.exists():
        return "Run `make reproduce` to produce docs/results/report.md."
    lines = RESULTS.read_text().splitlines()
    out, keep = [], False
    for line in lines:
        if line.startswith("## "):
            keep = line.startswith(("## Summary", "## Example"))
            if keep:
                out += ["", "#" + line] if out else ["#" + line]
            continue
        if keep and (line.startswith("* ") or line.startswith("|")):
            if line.startswith("* ") and out and not out[-1].startswith("* "):
                out.append("")
            if line.startswith("|") and out and not out[-1].startswith("|"):
                out.append("")
            out.append(line)
    return "\n".join(out).strip()


SECTIONS = {"topics": markdown_table, "parameters": describe_markdown, "results": results_summary}


def regenerate(text):
    for name, make in SECTIONS.items():
        pattern = re.compile(rf"(<!-- generated: {name} -->\n).*?(\n<!-- end: {name} -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"README has no generated section {name!r}")
        text = pattern.sub(lambda m: m.group(1) + make() + m.group(2), text)
    return text


if __name__ == "__main__":
    readme = ROOT / "README.md"
    readme.write_text(regenerate(readme.read_text()))
