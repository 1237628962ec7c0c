"""The README's generated sections must match the code they document."""
from pathlib import Path

from arm_ftc.parameters import describe_markdown
from arm_ftc.topics import markdown_table

README = (Path(__file__).resolve().parent.parent / 'README.md').read_text()


def test_parameter_reference_is_current():
    assert describe_markdown() in README, "regenerate the README's table with `arm-ftc params`"


def test_topic_table_is_current():
    assert markdown_table() in README


def test_readme_commands_exist():
    makefile = (Path(__file__).resolve().parent.parent / 'Makefile').read_text()
    for target in ('sim:', 'test:'):
        assert target in makefile
