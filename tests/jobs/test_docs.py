"""The README documents every scenario key and policy parameter (generated block up to date), and every
subcommand has complete help."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.jobs.cli import build_parser
from sim.jobs.docs import reference_markdown

ROOT = Path(__file__).resolve().parents[2]


def test_readme_reference_is_up_to_date():
    text = (ROOT / "README.md").read_text()
    assert reference_markdown() in text, "run: python -m sim.jobs.docs --write README.md"


def test_readme_quick_start_has_exactly_the_two_commands():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    assert [ln.strip() for ln in block.strip().splitlines()] == ["make demo", "make test"]


def _subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices


@pytest.mark.parametrize("name", sorted(_subcommands()))
def test_every_subcommand_is_documented(name):
    sub = _subcommands()[name]
    assert sub.description, name
    for action in sub._actions:
        if action.dest != "help":
            assert action.help, f"{name}: option {action.dest} has no help"
    assert f"keepsim {name}" in (ROOT / "README.md").read_text()
