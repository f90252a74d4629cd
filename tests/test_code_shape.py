"""The shape of the code: documented public arguments, module and function sizes, no
pointers outside the repository, plotting that leaves the caller's backend alone.

In the spirit of python-control's ``docstrings_test.py``: every argument of every
public function and class (the names in a module's ``__all__``) is described in its
numpydoc ``Parameters`` (or, for a dataclass, ``Attributes``) section.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import wormtrack

PACKAGE = Path(wormtrack.__file__).parent

MAX_MODULE_LINES = 1000
MAX_FUNCTION_CODE_LINES = 150

_SECTION = re.compile(r"^(Parameters|Attributes|Other Parameters)\s*$")
_RULE = re.compile(r"^-{3,}\s*$")
_ENTRY = re.compile(r"^(\*{0,2}[A-Za-z_]\w*(?:\s*,\s*\*{0,2}[A-Za-z_]\w*)*)\s*(?::|$)")


def _modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(wormtrack.__path__, "wormtrack."):
        if info.name.startswith("wormtrack.cli") or info.name.endswith("__main__"):
            continue
        names.append(info.name)
    return sorted(names)


def _documented_names(doc: str | None) -> set[str]:
    """Names listed in a numpydoc docstring's Parameters/Attributes sections."""
    names: set[str] = set()
    lines = inspect.cleandoc(doc or "").splitlines()
    section = None
    for i, line in enumerate(lines):
        if i + 1 < len(lines) and _RULE.match(lines[i + 1]):
            section = line.strip() if _SECTION.match(line.strip()) else None
            continue
        if section and not line.startswith(" "):
            entry = _ENTRY.match(line)
            if entry:
                names.update(n.strip().lstrip("*") for n in entry.group(1).split(","))
    return names


def _undocumented(module_name: str) -> list[str]:
    module = importlib.import_module(module_name)
    problems = []
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name, None)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)) or getattr(obj, "__module__", None) != module_name:
            continue
        try:
            signature = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        arguments = [p.name for p in signature.parameters.values()
                     if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        documented = _documented_names(obj.__doc__)
        if inspect.isclass(obj) and not dataclasses.is_dataclass(obj):
            documented |= _documented_names(obj.__init__.__doc__)
        missing = [a for a in arguments if a not in documented]
        if missing:
            problems.append(f"{name}({', '.join(missing)})")
    return problems


@pytest.mark.parametrize("module_name", _modules())
def test_public_arguments_are_documented(module_name):
    problems = _undocumented(module_name)
    assert not problems, f"{module_name}: arguments without a Parameters entry: {'; '.join(problems)}"


def test_the_docstring_check_reads_numpydoc():
    def sample(alpha, beta, *, gamma=1, **extra):
        """Do it.

        Parameters
        ----------
        alpha, beta : float
            Two numbers.
        **extra
            More.
        """

    assert _documented_names(sample.__doc__) == {"alpha", "beta", "extra"}


def _code_lines(node: ast.AST, docstring_lines: set[int], comment_lines: set[int]) -> int:
    lines = set(range(node.lineno, node.end_lineno + 1))
    return len(lines - docstring_lines - comment_lines)


def _sizes(path: Path):
    source = path.read_text()
    tree = ast.parse(source)
    docstrings: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                docstrings.update(range(first.lineno, first.end_lineno + 1))
    blank_or_comment = {i for i, line in enumerate(source.splitlines(), 1) if not line.strip() or line.strip().startswith("#")}
    functions = [(node.name, _code_lines(node, docstrings, blank_or_comment)) for node in ast.walk(tree)
                 if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))]
    return len(source.splitlines()), functions


@pytest.mark.parametrize("path", sorted(str(p.relative_to(PACKAGE.parent)) for p in PACKAGE.rglob("*.py")))
def test_modules_and_functions_are_small(path):
    lines, functions = _sizes(PACKAGE.parent / path)
    too_long = [f"{name} ({n} code lines)" for name, n in functions if n > MAX_FUNCTION_CODE_LINES]
    assert lines <= MAX_MODULE_LINES, f"{path} has {lines} lines"
    assert not too_long, f"{path}: functions over {MAX_FUNCTION_CODE_LINES} code lines: {', '.join(too_long)}"


def test_no_pointers_outside_the_repository():
    pattern = re.compile(r"\bissues? #?\d+|\.\./shared|NOTES-tracking|MODEL\.md|/work/", re.IGNORECASE)
    found = [f"{p.relative_to(PACKAGE.parent)}:{i}" for p in PACKAGE.rglob("*.py")
             for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, f"references to issue numbers or files outside the repository: {', '.join(found)}"


@pytest.mark.slow
def test_plotting_leaves_the_backend_alone():
    # A fresh interpreter with a backend of its own choosing: importing the plots and
    # drawing one must neither switch it nor register the figure with pyplot.
    code = (
        "import matplotlib; matplotlib.use('svg'); import numpy as np, pandas as pd\n"
        "import wormtrack.plots as p\n"
        "fig = p.plot_phase_sweep(pd.DataFrame({'phi_rad': [0.0, 1.0], 'x1_final_m': [0.0, 1.0], 'x2_final_m': [1.0, 0.0]}))\n"
        "import sys; assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules or not __import__('matplotlib.pyplot').pyplot.get_fignums()\n"
        "print(type(fig).__name__)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "Figure"
