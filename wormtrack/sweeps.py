"""Sweeps of the section-5 feedforward model: figure 7(c), figure 7(d) and the readings
the paper leaves open.

A sweep is a grid of feedforward settings, each simulated for ``duration_s`` with
only the final positions kept. The grid is cut into chunks of ``chunk`` runs, each
one call of :func:`~wormtrack.simulate.simulate_batch` (numba runs it over the
cores). The chunks run in this process one after another, or as tasks on a Dask
distributed cluster when a ``scheduler`` is given; both run the same chunk function
on the same chunks, so the table is the same to the last bit.

References
----------
Ge et al. (2019), section 5 and figure 7(c, d).
"""

from __future__ import annotations

import inspect
import math
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Sequence

import numba
import numpy as np
import pandas as pd

from wormtrack.errors import InputError, WormtrackError, check_all
from wormtrack.gait import feedforward_inputs
from wormtrack.model import RobotParams
from wormtrack.simulate import SimOptions, simulate_batch

__all__ = ["phase_sweep", "frequency_sweep", "convention_sweep"]


@dataclass(frozen=True)
class _Chunk:
    """One task of a sweep: picklable, so that a Dask worker can run it."""

    params: RobotParams
    settings: tuple[dict, ...]
    duration_s: float
    options: SimOptions


def _run_chunk(chunk: _Chunk) -> pd.DataFrame:
    """Final positions of one chunk's runs.

    Inputs are built chunk by chunk: 625 full-rate input sets would take ~1 GB.
    """
    inputs = [feedforward_inputs(chunk.duration_s, chunk.params.ts, **s) for s in chunk.settings]
    runs = simulate_batch([chunk.params] * len(inputs), inputs, options=chunk.options, final_only=True)
    return runs.final_positions()


@contextmanager
def _numba_threads(jobs: int | None):
    """Run numba's parallel loops on ``jobs`` threads (None: as many as it may use)."""
    if jobs is None:
        yield
        return
    before = numba.get_num_threads()
    numba.set_num_threads(jobs)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _chunk_results(chunks: Sequence[_Chunk], scheduler: Any, jobs: int | None):
    """``(index, table, error)`` of each chunk as it completes, here or on the cluster."""
    if scheduler is not None:
        from wormtrack.cluster import dask_map

        yield from dask_map(_run_chunk, chunks, scheduler, name="wormtrack-sweep")
        return
    with _numba_threads(jobs):
        for index, chunk in enumerate(chunks):
            yield index, _run_chunk(chunk), None


def _setting_problems(params: RobotParams, settings: Sequence[dict]) -> list[str]:
    """What :func:`~wormtrack.gait.feedforward_inputs` would refuse in any grid point.

    Checked here on a two-sample grid (a fraction of a millisecond each), before any
    run, so that a bad value stops the sweep at once, here or on a cluster, with the
    same message.
    """
    accepted = set(inspect.signature(feedforward_inputs).parameters) - {"duration_s", "ts"}
    unknown = sorted({name for s in settings for name in s} - accepted)
    if unknown:
        return [f"unknown feedforward settings {', '.join(f'`{name}`' for name in unknown)} "
                f"(known: {', '.join(sorted(accepted))})"]
    problems: dict[str, None] = {}
    for s in settings:
        try:
            feedforward_inputs(2 * params.ts, params.ts, **s)
        except InputError as error:
            problems[str(error)] = None
    return list(problems)


def _fixed_settings(feedforward: dict, swept: tuple[str, ...], sweep: str) -> dict:
    """The fixed settings of a sweep, refusing those it sweeps (they would make every run the same)."""
    clash = [name for name in swept if name in feedforward]
    if clash:
        raise InputError(f"{sweep}: {', '.join(f'`{name}`' for name in clash)} is swept, not a fixed setting")
    return feedforward


def _feedforward_sweep(params: RobotParams, settings: Sequence[dict], duration_s: float, options: SimOptions | None,
                       chunk: int, scheduler: Any, jobs: int | None, progress: bool) -> pd.DataFrame:
    """The settings' table with each run's final positions beside it, in grid order."""
    from tqdm import tqdm

    most_threads = numba.config.NUMBA_NUM_THREADS
    check_all([
        None if settings else "the grid is empty: give at least one value on each axis",
        None if isinstance(chunk, (int, np.integer)) and chunk >= 1 else f"`chunk` must be a whole number >= 1, not {chunk!r}",
        None if jobs is None or isinstance(jobs, (int, np.integer)) and 1 <= jobs <= most_threads else (
            f"`jobs` must be a whole number from 1 to {most_threads} (the threads numba may use), not {jobs!r}"
        ),
        None if math.isfinite(duration_s) and duration_s > 0 else f"`duration_s` must be positive, not {duration_s!r}",
        *_setting_problems(params, settings),
    ], context="sweep")
    opts = options or SimOptions()
    settings = [dict(s) for s in settings]
    chunks = [_Chunk(params, tuple(settings[start:start + chunk]), float(duration_s), opts)
              for start in range(0, len(settings), chunk)]
    finals: list[pd.DataFrame | None] = [None] * len(chunks)
    with tqdm(total=len(settings), desc="sweep", unit="run", disable=not progress, file=sys.stderr,
              dynamic_ncols=True, leave=False) as bar:
        for index, table, error in _chunk_results(chunks, scheduler, jobs):
            if error is not None:
                raise WormtrackError(f"sweep: runs {index * chunk + 1}-{index * chunk + len(chunks[index].settings)} "
                                     f"of {len(settings)} failed {error}")
            finals[index] = table
            bar.update(len(chunks[index].settings))
    return pd.concat([pd.DataFrame(settings), pd.concat(finals, ignore_index=True)], axis=1)


_RUN_DOC = """
    duration_s : float
        Length of each run, s.
    options : SimOptions, optional
        Simulator options.
    chunk : int
        Runs per batch: the memory bound here, and one task on a Dask cluster.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://host:8786``) or client: the chunks run on
        that cluster instead of here. The table is identical to the local one.
    jobs : int, optional
        Threads of the local run (default: all numba may use); ignored with ``scheduler``.
    progress : bool
        A progress bar on stderr, in runs.
    **feedforward
        Further fixed settings of :func:`wormtrack.gait.feedforward_inputs`.

    Raises
    ------
    InputError
        An empty grid, a bad setting, or a scheduler that cannot be reached.
    WormtrackError
        A chunk failed on the cluster (its worker died, say).
"""


def _with_run_doc(function):
    function.__doc__ = function.__doc__.rstrip() + "\n" + _RUN_DOC
    return function


@_with_run_doc
def phase_sweep(
    params: RobotParams | None = None,
    phis_rad: Sequence[float] | None = None,
    *,
    duration_s: float = 60.0,
    options: SimOptions | None = None,
    chunk: int = 64,
    scheduler: Any = None,
    jobs: int | None = None,
    progress: bool = False,
    **feedforward,
) -> pd.DataFrame:
    """Figure 7(d): final positions after ``duration_s`` for each phase difference φ.

    Returns a DataFrame ``phi_rad, x1_final_m, x2_final_m, x_cm_final_m`` (plus the
    fixed settings).

    Parameters
    ----------
    params : RobotParams, optional
        The model (default :class:`~wormtrack.model.RobotParams`).
    phis_rad : sequence of float, optional
        Phase differences, rad (default 65 in [0, 2π]).
    """
    phis = np.linspace(0.0, 2 * math.pi, 65) if phis_rad is None else np.asarray(phis_rad, dtype=float)
    fixed = _fixed_settings(feedforward, ("phi_rad",), "phase_sweep")
    settings = [{"phi_rad": float(phi), **fixed} for phi in phis]
    return _feedforward_sweep(params or RobotParams(), settings, duration_s, options, chunk, scheduler, jobs, progress)


@_with_run_doc
def frequency_sweep(
    params: RobotParams | None = None,
    fa_freqs_hz: Sequence[float] | None = None,
    friction_freqs_hz: Sequence[float] | None = None,
    *,
    duration_s: float = 60.0,
    options: SimOptions | None = None,
    chunk: int = 64,
    scheduler: Any = None,
    jobs: int | None = None,
    progress: bool = False,
    **feedforward,
) -> pd.DataFrame:
    """Figure 7(c): final positions over a grid of fa and friction frequencies.

    The default grid is 25 x 25 frequencies in [0.01, 1] Hz, i.e. [0.02π, 2π]
    rad/s as in the paper. Returns ``fa_freq_hz, friction_freq_hz, x1_final_m,
    x2_final_m, x_cm_final_m``, one row per grid point.

    Parameters
    ----------
    params : RobotParams, optional
        The model (default :class:`~wormtrack.model.RobotParams`).
    fa_freqs_hz, friction_freqs_hz : sequence of float, optional
        Frequencies of the force and of the anchors' square waves, Hz.
    """
    default = np.linspace(0.01, 1.0, 25)
    fa_f = default if fa_freqs_hz is None else np.asarray(fa_freqs_hz, dtype=float)
    fr_f = default if friction_freqs_hz is None else np.asarray(friction_freqs_hz, dtype=float)
    fixed = _fixed_settings(feedforward, ("fa_freq_hz", "friction_freq_hz"), "frequency_sweep")
    settings = [
        {"fa_freq_hz": float(a), "friction_freq_hz": float(b), **fixed}
        for a in fa_f for b in fr_f
    ]
    return _feedforward_sweep(params or RobotParams(), settings, duration_s, options, chunk, scheduler, jobs, progress)


@_with_run_doc
def convention_sweep(
    params: RobotParams | None = None,
    *,
    fa_phases_rad: Sequence[float] | None = None,
    duties: Sequence[float] = (0.3, 0.4, 0.5, 0.6, 0.7),
    lagging_anchors: Sequence[str] = ("back", "front"),
    duration_s: float = 60.0,
    options: SimOptions | None = None,
    chunk: int = 64,
    scheduler: Any = None,
    jobs: int | None = None,
    progress: bool = False,
    **feedforward,
) -> pd.DataFrame:
    """The readings of section 5 the paper leaves open, swept: which anchor lags,
    the duty cycle of the square waves and the phase of fa against them.

    Returns one row per reading with its final positions; the figure-7(a) reading
    is the one whose ``x_cm_final_m`` is about 2.4 m.

    Parameters
    ----------
    params : RobotParams, optional
        The model (default :class:`~wormtrack.model.RobotParams`).
    fa_phases_rad : sequence of float, optional
        Phases of fa against the square waves, rad (default 24 in [0, 2π)).
    duties : sequence of float
        Duty cycles of the square waves.
    lagging_anchors : sequence of {"back", "front"}
        Which anchor lags.
    """
    phases = np.linspace(0.0, 2 * math.pi, 24, endpoint=False) if fa_phases_rad is None else np.asarray(fa_phases_rad)
    fixed = _fixed_settings(feedforward, ("lagging_anchor", "duty", "fa_phase_rad"), "convention_sweep")
    settings = [
        {"lagging_anchor": lag, "duty": float(duty), "fa_phase_rad": float(phase), **fixed}
        for lag in lagging_anchors for duty in duties for phase in phases
    ]
    return _feedforward_sweep(params or RobotParams(), settings, duration_s, options, chunk, scheduler, jobs, progress)
