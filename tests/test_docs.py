"""The docs against the code: README's Commands table against the parser, docs/layout.md
against the package's modules and their ``May use:`` lines against their imports.

Each check reads the documents as a reader would (the table rows, the module paths) and
compares them with what exists, both ways, so a renamed option or module fails here first.
"""

from __future__ import annotations

import argparse
import ast
import io
import re
import tokenize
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


# ------------------------------------------------------- docs/layout.md against the package

MODULE_PATH = re.compile(r"`([\w/]+\.py)`")


def _package_modules() -> set[str]:
    """Every module file of primopt, as a path relative to ``primopt/``."""
    return {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")}


def _layout_modules() -> set[str]:
    """Every module path layout.md names, relative to ``primopt/`` (tests and scripts apart)."""
    paths = MODULE_PATH.findall(LAYOUT.read_text())
    return {p.removeprefix("primopt/") for p in paths if not p.startswith(("tests/", "scripts/"))}


def test_layout_names_every_module_of_the_package():
    missing = sorted(_package_modules() - _layout_modules())
    assert not missing, f"modules docs/layout.md does not describe: {missing}"


def test_layout_names_no_module_that_does_not_exist():
    stale = sorted(_layout_modules() - _package_modules())
    assert not stale, f"docs/layout.md names modules that do not exist: {stale}"


def test_layout_names_every_room():
    text = LAYOUT.read_text()
    rooms = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert {"reach", "robot", "synthesis", "tasks", "paper", "human", "viz", "cli"} <= rooms
    missing = sorted(r for r in rooms if f"`{r}/`" not in text)
    assert not missing, f"rooms docs/layout.md does not present: {missing}"


# ------------------------------------------------ each module's May use line against its imports

MAY_USE = re.compile(r"May use:(.*)", re.S)
NAMED = re.compile(r":mod:`~?(primopt[\w.]*)`")


def _dotted(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(dotted: str) -> bool:
    base = PACKAGE.parent.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _primopt_imports(tree: ast.AST) -> set[str]:
    """The primopt modules a module imports (deferred imports too); ``from primopt.x import
    y`` counts as ``primopt.x.y`` where ``y`` is a module, else as ``primopt.x``."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "primopt"}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            if node.module.split(".")[0] != "primopt":
                continue
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if _is_module(sub) else node.module)
    return found


def _allowed(imported: str, named: set[str], may_use: str, module: str) -> bool:
    """Whether ``imported`` is named: itself, its room, or "its own modules" of a room."""
    if imported in named:
        return True
    if any(imported.startswith(n + ".") for n in named if n != "primopt"):
        return True
    room = ".".join(module.split(".")[:2])
    return "its own modules" in may_use and imported.startswith(room + ".")


def _may_use_mismatches(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    doc = ast.get_docstring(tree) or ""
    match = MAY_USE.search(doc)
    if match is None:
        return ["no May use line"]
    may_use = " ".join(match.group(1).split())
    named = set(NAMED.findall(may_use))
    module = _dotted(path)
    return [
        imported
        for imported in sorted(_primopt_imports(tree) - {module})
        if not _allowed(imported, named, may_use, module)
    ]


def test_every_may_use_line_names_what_its_module_imports():
    mismatches = {
        path.relative_to(PACKAGE).as_posix(): bad
        for path in sorted(PACKAGE.rglob("*.py"))
        if (bad := _may_use_mismatches(path))
    }
    assert not mismatches, f"imports that the May use line does not name: {mismatches}"


def test_the_may_use_check_sees_an_unnamed_import(tmp_path):
    module = PACKAGE / "movement.py"
    fake = tmp_path / "fake.py"
    fake.write_text('"""A module.\n\nMay use: :mod:`primopt.errors`.\n"""\nimport primopt.arm\n')
    tree = ast.parse(fake.read_text())
    assert _primopt_imports(tree) == {"primopt.arm"}
    named = set(NAMED.findall(MAY_USE.search(ast.get_docstring(tree)).group(1)))
    assert not _allowed("primopt.arm", named, "", _dotted(module))
    assert _allowed("primopt.errors", named, "", _dotted(module))


# ------------------------------------------------------------- no measurements in docstrings

#: Phrases of a measurement (numbers that go stale): "measured on 3 of 8", "measured, 1,000",
#: "0.8x the time", "6-20x faster", "7 iterations instead of 12".
MEASUREMENT = re.compile(
    r"\bmeasured,? (on |at |in |down |up )?~?\d"
    r"|\b\d+(\.\d+)?(-\d+(\.\d+)?)?x (the|faster|slower|fewer|more|GN)"
    r"|\b\d+ iterations instead of \d+",
    re.IGNORECASE,
)


def _doc_texts(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every docstring and comment of a module, whitespace collapsed."""
    source = path.read_text()
    texts = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            if doc := ast.get_docstring(node, clean=False):
                texts.append((getattr(node, "lineno", 1), " ".join(doc.split())))
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            texts.append((token.start[0], token.string))
    return texts


def test_no_measurements_in_docstrings_or_comments():
    """Numbers measured once live in docs/benchmarks.md with their command, not in the code."""
    found = [
        f"{path.relative_to(PACKAGE)}:{line}: ...{text[max(0, m.start() - 30) : m.end() + 20]}..."
        for path in sorted(PACKAGE.rglob("*.py"))
        for line, text in _doc_texts(path)
        for m in MEASUREMENT.finditer(text)
    ]
    assert not found, "measurements in the code (move them to docs/benchmarks.md):\n" + "\n".join(
        found
    )


def test_the_measurement_check_sees_one():
    assert MEASUREMENT.search("(7 iterations instead of 12, median at K = 20)")
    assert MEASUREMENT.search("measured on 3 of 8 queries")
    assert MEASUREMENT.search("solves measured 0.65x the CPU time")
    assert not MEASUREMENT.search("the measured fingertip, shape (N, 3), m")
