"""The package map: every advertised name resolves, type checkers see the same names,
and ``import wormtrack`` is light."""

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import wormtrack


def test_every_exported_name_resolves():
    missing = [name for name in wormtrack.__all__ if not hasattr(wormtrack, name)]
    assert missing == []
    assert wormtrack.RobotParams().k == 200.0
    assert callable(wormtrack.analyze_video) and callable(wormtrack.fit_model)
    assert set(wormtrack.__all__) <= set(dir(wormtrack))


def _type_checking_block() -> ast.If:
    """The ``if TYPE_CHECKING:`` block of ``wormtrack/__init__.py``."""
    tree = ast.parse(Path(wormtrack.__file__).read_text())
    blocks = [node for node in tree.body if isinstance(node, ast.If)
              and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"]
    assert len(blocks) == 1, "one `if TYPE_CHECKING:` block of explicit imports"
    return blocks[0]


def test_type_checkers_see_every_lazy_export():
    # IDEs and type checkers do not run __getattr__: each lazy name must also be imported
    # explicitly, from the module that __getattr__ loads it from, as an explicit re-export.
    block = _type_checking_block()
    imports: dict[str, set[str]] = {}
    for node in block.body:
        assert isinstance(node, ast.ImportFrom) and node.module.startswith("wormtrack."), ast.dump(node)
        assert all(alias.asname == alias.name for alias in node.names), f"write `X as X` in {node.module}"
        imports.setdefault(node.module.removeprefix("wormtrack."), set()).update(a.name for a in node.names)
    expected = {module: set(names) for module, names in wormtrack._EXPORTS.items()}
    assert imports == expected
    assert set(wormtrack.__all__) == {"__version__"} | set().union(*expected.values())
    # The block itself runs and gives the very objects the lazy lookup loads.
    seen: dict[str, object] = {}
    exec(compile(ast.Module(body=block.body, type_ignores=[]), wormtrack.__file__, "exec"), seen)
    wrong = [name for name, module in wormtrack._HOME.items()
             if seen[name] is not getattr(importlib.import_module(f"wormtrack.{module}"), name)]
    assert wrong == []


def test_import_does_not_load_the_heavy_stages():
    code = "import sys, wormtrack; print(sorted(m for m in ('cv2', 'numba', 'dask', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
