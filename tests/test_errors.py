"""The exception family: every error primopt raises on purpose is defined in primopt.errors."""

import ast
from pathlib import Path

import primopt.errors as errors

PACKAGE = Path(errors.__file__).parent


def _family() -> set[str]:
    """Names of the classes of primopt.errors that derive from PrimoptError."""
    return {
        name
        for name, value in vars(errors).items()
        if isinstance(value, type) and issubclass(value, errors.PrimoptError)
    }


def test_no_error_class_outside_the_family_module():
    family = _family()
    strays = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == PACKAGE / "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = {b.id for b in node.bases if isinstance(b, ast.Name)}
                if bases & family or node.name.endswith("Error"):
                    strays.append(f"{path.relative_to(PACKAGE)}: {node.name}")
    assert not strays, f"error classes outside primopt/errors.py: {strays}"


def test_moved_errors_keep_their_exit_codes_and_old_import_paths():
    from primopt.robot.export import LimitError
    from primopt.robot.replay import SimulatorError

    assert LimitError is errors.LimitError and LimitError.exit_code == 1
    assert SimulatorError is errors.SimulatorError and SimulatorError.exit_code == 2
    error = errors.LimitError("movement 0 breaks velocity", [{"movement": 0}])
    assert str(error) == "movement 0 breaks velocity" and error.reports == [{"movement": 0}]
