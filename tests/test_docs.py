"""The docs against the code: README's Commands table against the parser, docs/layout.md
against the package's modules and their ``May use:`` lines against their imports.

Each check reads the documents as a reader would (the table rows, the module paths) and
compares them with what exists, both ways, so a renamed option or module fails here first.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

import primopt
from primopt.cli import build_parser

PACKAGE = Path(primopt.__file__).parent
ROOT = PACKAGE.parent
README = ROOT / "README.md"
LAYOUT = ROOT / "docs" / "layout.md"

OPTION = re.compile(r"--[a-z][a-z0-9-]*")
CODE = re.compile(r"`([^`]+)`")
#: Options every command has and no row repeats.
EVERYWHERE = {"--help"}


# ---------------------------------------------------------------- README against the parser


def _leaf_parsers() -> dict[tuple[str, ...], argparse.ArgumentParser]:
    """(command words) -> parser, for every command that runs (no subcommand of its own)."""
    found: dict[tuple[str, ...], argparse.ArgumentParser] = {}

    def walk(parser: argparse.ArgumentParser, words: tuple[str, ...]) -> None:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs and words:
            found[words] = parser
        for action in subs:
            for name, sub in action.choices.items():
                walk(sub, (*words, name))

    walk(build_parser(), ())
    return found


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings if s.startswith("--")}


def _commands_section() -> str:
    text = README.read_text()
    return text.split("\n## Commands\n", 1)[1].split("\n## ", 1)[0]


def _rows() -> list[tuple[str, str]]:
    """(synopsis, description) of each row of the Commands table (``\\|`` is a plain bar)."""
    rows = []
    for line in _commands_section().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 2 and cells[0].startswith("`primopt "):
            rows.append((cells[0].replace("\\|", "|"), cells[1].replace("\\|", "|")))
    return rows


def _words(synopsis: str, commands: set[tuple[str, ...]]) -> tuple[str, ...]:
    """The command words of a synopsis: the longest known command it starts with."""
    tokens = synopsis.strip("`").split()[1:]
    for n in range(len(tokens), 0, -1):
        if tuple(tokens[:n]) in commands:
            return tuple(tokens[:n])
    raise AssertionError(f"README row names no command: {synopsis}")


def _arm_options() -> set[str]:
    """The options ``ARM`` stands for: the code span after "`ARM` selects the robot:"."""
    section = _commands_section()
    paragraph = section.split("`ARM` selects the robot:", 1)[1]
    return set(OPTION.findall(CODE.search(paragraph).group(1)))


def _row_options(synopsis: str, description: str, commands: set[str]) -> set[str]:
    """The options a row gives its command; ``ARM`` expanded, other commands' spans left out.

    A code span of the description that starts with another command (``reach --model ...``)
    is about that command.
    """
    options = set(OPTION.findall(synopsis))
    if re.search(r"\bARM\b", synopsis):
        options |= _arm_options()
    for span in CODE.findall(description):
        if span.split()[0] not in commands:
            options |= set(OPTION.findall(span))
    return options


def test_every_command_has_one_readme_row():
    leaves = _leaf_parsers()
    named = [_words(synopsis, set(leaves)) for synopsis, _ in _rows()]
    assert sorted(named) == sorted(set(named)), "a command has two rows"
    assert set(named) == set(leaves), (
        f"commands without a row: {sorted(set(leaves) - set(named))}; "
        f"rows of no command: {sorted(set(named) - set(leaves))}"
    )


def test_the_arm_paragraph_is_the_arm_options():
    assert "--model" in _arm_options() and "--tip-frame" in _arm_options()


@pytest.mark.parametrize("synopsis, description", _rows(), ids=lambda s: s[:30])
def test_a_readme_row_lists_its_commands_options(synopsis, description):
    leaves = _leaf_parsers()
    words = _words(synopsis, set(leaves))
    first_words = {w[0] for w in leaves}
    listed = _row_options(synopsis, description, first_words)
    accepted = _options(leaves[words])
    command = " ".join(words)
    refused, unlisted = sorted(listed - accepted), sorted(accepted - EVERYWHERE - listed)
    assert not refused, f"README lists for {command} what it refuses: {refused}"
    assert not unlisted, f"{command} accepts what README does not list: {unlisted}"


def test_the_option_check_sees_a_wrong_row():
    """The comparison itself: an option a command refuses and one README forgets are found."""
    leaves = _leaf_parsers()
    first_words = {w[0] for w in leaves}
    listed = _row_options(
        "`primopt reach [ARM] --gravity`", "`synthesize --samples J`", first_words
    )
    assert "--gravity" in listed and "--samples" not in listed
    assert "--gravity" not in _options(leaves[("reach",)])


def test_the_global_options_are_in_the_readme():
    parser = build_parser()
    text = README.read_text()
    missing = sorted(o for o in _options(parser) - EVERYWHERE - {"--version"} if o not in text)
    assert not missing, f"global options of primopt missing from README: {missing}"
