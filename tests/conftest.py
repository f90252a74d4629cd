"""Fixtures shared by the whole suite.

Inputs that several test files need (the real recordings, the shipped samples) are
defined here once; session-scoped, so that session fixtures of the test files can use
them. Tests that take seconds or more are marked ``slow``: ``python -m pytest -q -m
"not slow"`` is the quick check, ``python -m pytest -q`` the whole suite.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"
REALDATA = SHARED / "realdata"
SAMPLES = REPO_ROOT / "datasets" / "samples"  # the shipped sample experiments


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20190418)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="session")
def realdata() -> Path:
    if not REALDATA.is_dir():
        pytest.fail(f"real recordings expected at {REALDATA} (the shared/ folder beside the checkout)")
    return REALDATA

