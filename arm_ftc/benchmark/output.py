"""What each benchmark's command line does with its figures: print the table, save the JSON."""
import json
from pathlib import Path
import sys


def log(text):
    """Print a progress line on standard error at once (the table goes to standard output)."""
    print(text, file=sys.stderr, flush=True)


def print_and_save(result, table, json_path=None):
    """Print `table`, the result's text; with `json_path`, write `result` there as JSON."""
    print(table)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=2) + '\n')
