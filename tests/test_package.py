"""The package map: every advertised name resolves, and ``import wormtrack`` is light."""

import subprocess
import sys

import wormtrack


def test_every_exported_name_resolves():
    missing = [name for name in wormtrack.__all__ if not hasattr(wormtrack, name)]
    assert missing == []
    assert wormtrack.RobotParams().k == 200.0
    assert callable(wormtrack.analyze_video) and callable(wormtrack.fit_model)


def test_import_does_not_load_the_heavy_stages():
    code = "import sys, wormtrack; print(sorted(m for m in ('cv2', 'numba', 'dask', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
