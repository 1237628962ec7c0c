"""The README's generated sections match the code; its two commands do what it says."""
from pathlib import Path
import re

from arm_ftc.parameters import describe_markdown
from arm_ftc.topics import markdown_table

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / 'README.md').read_text()


def makefile_recipes():
    """Return {target: [recipe lines]} of the Makefile's rules."""
    recipes, target = {}, None
    for line in (ROOT / 'Makefile').read_text().splitlines():
        rule = re.match(r'^([\w.-]+):', line)
        if rule:
            target = rule.group(1)
            recipes[target] = []
        elif line.startswith('\t') and target is not None:
            recipes[target].append(line.strip())
        elif not line.strip().startswith('#'):
            target = None
    return recipes


def test_parameter_reference_is_current():
    assert describe_markdown() in README, "regenerate the README's table with `arm-ftc params`"


def test_topic_table_is_current():
    assert markdown_table() in README


def test_the_two_commands_run_the_simulation_and_the_whole_suite():
    """`make sim` runs `arm-ftc sim`; `make test` (what CI runs) runs pytest on all of test/."""
    commands = re.findall(r'^(make \w+)\s+#', README, flags=re.MULTILINE)
    assert commands == ['make sim', 'make test'], commands
    recipes = makefile_recipes()
    assert recipes['sim'] == ['$(BIN)/arm-ftc sim --params-file $(PARAMS)'], recipes['sim']
    (test,) = recipes['test']
    assert test.startswith('$(BIN)/python -m pytest ') and test.split()[-1] == 'test', test
    ci = [line for line in (ROOT / '.ci' / 'run').read_text().splitlines()
          if line and not line.startswith(('#', 'set ', 'cd '))]
    assert ci == ['make test'], ci
