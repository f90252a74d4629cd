"""Stride-wise multiple shooting: simulate every segment of the record from its rest.

Each segment runs from the middle of one rest to the middle of the next (the last
one to the end of the record). It starts from the measured positions of that
rest with zero velocities and is compared with the measured positions until the
next cut, so simulation errors cannot pile up over strides. All segments of many
parameter sets run in a few :func:`~wormtrack.simulate.simulate_batch` calls.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd

from wormtrack.gait import ActuationInputs
from wormtrack.model import RobotParams
from wormtrack.simulate import SimOptions, simulate_batch

__all__ = ["ShootingProblem"]

REJECTED_RESIDUAL_M = 1.0
"""Residual given to every sample of a parameter set the model rejects (invalid RobotParams)."""


def _band_extremes(band_fa: np.ndarray, band_inf: np.ndarray) -> tuple[np.ndarray, ...] | None:
    """Largest and smallest force of each segment's band in each on/off anchor state.

    Returns ``(fa_max, fa_min, inf1, inf2)``, each (S, 4) over the four states (NaN
    where a state does not occur), or None when an anchor is partly inflated
    somewhere in a band (then the band is computed step by step).
    """
    live = np.isfinite(band_fa)
    inf = band_inf[live]
    if not np.all((inf == 0.0) | (inf == 1.0)):
        return None
    states = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    fa_max = np.full((band_fa.shape[0], 4), np.nan)
    fa_min = np.full((band_fa.shape[0], 4), np.nan)
    for c, (a, b) in enumerate(states):
        member = live & (band_inf[:, :, 0] == a) & (band_inf[:, :, 1] == b)
        seen = member.any(axis=1)
        fa_max[seen, c] = np.where(member, band_fa, -np.inf).max(axis=1)[seen]
        fa_min[seen, c] = np.where(member, band_fa, np.inf).min(axis=1)[seen]
    inf1 = np.broadcast_to(states[:, 0], fa_max.shape)
    inf2 = np.broadcast_to(states[:, 1], fa_max.shape)
    return fa_max, fa_min, inf1, inf2


class ShootingProblem:
    """The segments of one record and their simulation for many parameter sets at once.

    Parameters
    ----------
    t, back, front : arrays (n,)
        Video times and measured positions (relative to the first rest), NaN allowed.
    rests : DataFrame
        From :func:`~wormtrack.fit.rests.find_rests`, positions relative to the first rest.
    inputs : ActuationInputs
        The actuation on the simulation grid; before its first sample the robot is
        taken to idle with the first sample's inputs.
    simulation : SimOptions
        Simulator options.
    half_window_s : float
        Half the rest-detection window: the data show a rest until this long before
        a rest's last frame.
    max_runs_per_call : int
        Simulations per batched call.

    Notes
    -----
    Each candidate comes with a time offset (inputs time = video time + offset) and
    an extension offset ``e0`` (the measured front-back distance minus the
    simulated one: the first rest need not be exactly the spring's rest length).
    A block that has just stopped often rests at the edge of its static band, so a
    starting extension measured a tenth of a millimetre off can set it sliding at
    once; each start is therefore moved, by the least amount, into the band in
    which the candidate model keeps both blocks stuck for as long as the data show
    the rest.
    """

    def __init__(self, t: np.ndarray, back: np.ndarray, front: np.ndarray, rests: pd.DataFrame,
                 inputs: ActuationInputs, simulation: SimOptions, *, half_window_s: float, max_runs_per_call: int = 256):
        self.t = np.asarray(t, dtype=float)
        self.inputs, self.simulation = inputs, simulation
        self.ts = inputs.ts
        self.max_runs_per_call = int(max_runs_per_call)
        n = self.t.size
        firsts, lasts = rests["first"].to_numpy(dtype=int), rests["last"].to_numpy(dtype=int)
        self.cuts = (firsts + lasts) // 2
        self.ends = np.append(self.cuts[1:], n)
        self.n_seg = len(self.cuts)
        self.x0 = np.column_stack([rests["back_x_m"], rests["front_x_m"], np.zeros(self.n_seg), np.zeros(self.n_seg)])
        self.seg_of = np.concatenate([np.full(e - c, j) for j, (c, e) in enumerate(zip(self.cuts, self.ends))])
        self.index = np.concatenate([np.arange(c, e) for c, e in zip(self.cuts, self.ends)])
        obs = np.concatenate([np.asarray(back, dtype=float)[self.index], np.asarray(front, dtype=float)[self.index]])
        self.valid = np.isfinite(obs)
        self.obs = np.where(self.valid, obs, 0.0)
        self.n_valid = int(self.valid.sum())
        # One window length for all segments, so that any mix of offsets shares a batch.
        self.length = int(math.ceil((self.t[self.ends - 1] - self.t[self.cuts]).max() / self.ts + 0.5)) + 3
        band_end = np.maximum(self.t[lasts] - half_window_s, self.t[self.cuts])
        self.band_len = np.maximum(np.round((band_end - self.t[self.cuts]) / self.ts).astype(int) + 1, 1)
        self.band_width = int(self.band_len.max())
        self.n_simulations = 0
        self._stacks: dict[bytes, tuple[list[ActuationInputs], np.ndarray, np.ndarray]] = {}
        self._windows: dict[tuple[int, int], tuple[ActuationInputs, np.ndarray, np.ndarray]] = {}

    def segment_of_residual(self) -> np.ndarray:
        """Segment of each residual (both casings), shape (2 n,)."""
        return np.concatenate([self.seg_of, self.seg_of])

    def _window(self, segment: int, start: int) -> tuple[ActuationInputs, np.ndarray, np.ndarray]:
        key = (segment, start)
        cached = self._windows.get(key)
        if cached is None:
            inp = self.inputs
            last = len(inp.t_s) - 1
            sl = np.clip(np.arange(start, start + self.length), 0, last)
            window = ActuationInputs(np.arange(self.length) * self.ts, inp.fa_n[sl], inp.inflated[sl])
            band = np.clip(start + np.arange(self.band_width), 0, last)
            live = np.arange(self.band_width) < self.band_len[segment]
            cached = (window, np.where(live, inp.fa_n[band], np.nan), inp.inflated[band])
            if len(self._windows) > 20000:
                self._windows.clear()
            self._windows[key] = cached
        return cached

    def _all_windows(self, starts: np.ndarray) -> tuple[list[ActuationInputs], np.ndarray, np.ndarray]:
        key = starts.tobytes()
        cached = self._stacks.get(key)
        if cached is None:
            parts = [self._window(j, int(s)) for j, s in enumerate(starts)]
            band_fa, band_inf = np.stack([p[1] for p in parts]), np.stack([p[2] for p in parts])
            cached = ([p[0] for p in parts], band_fa, band_inf, _band_extremes(band_fa, band_inf))
            if len(self._stacks) > 256:
                self._stacks.clear()
            self._stacks[key] = cached
        return cached

    def _starts(self, params: RobotParams, band_fa: np.ndarray, band_inf: np.ndarray, e0: float,
                positions: np.ndarray | None = None, extremes: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
        """Starting states of every segment for one candidate, moved into its stick band.

        ``extremes`` (from :func:`_band_extremes`, for on/off anchors) gives the same
        band from the extreme forces of each anchor state instead of every step.
        """
        x0 = self.x0.copy()
        if positions is not None:
            x0[:, :2] = positions
        x0[:, 1] -= e0
        mu_s, _ = params.friction_table()
        normal = params.normal_forces
        g_along = params.g * math.sin(params.incline_rad)
        g1, g2 = -params.m1 * g_along, -params.m2 * g_along
        if extremes is None:
            mu1 = mu_s[0, 0] + (mu_s[0, 1] - mu_s[0, 0]) * band_inf[:, :, 0]
            mu2 = mu_s[1, 0] + (mu_s[1, 1] - mu_s[1, 0]) * band_inf[:, :, 1]
        k = max(params.k, 1e-12)
        # fn1 = k e - fa + g1 and fn2 = -k e + fa + g2 (eq. 8 at rest) must stay within their static bands.
        if extremes is not None:
            # The bounds rise with fa at fixed friction, and rounding keeps that order, so the extreme
            # over the steps of one anchor state is the bound at that state's extreme force: exact.
            fa_max, fa_min, inf1, inf2 = extremes
            mu1 = mu_s[0, 0] + (mu_s[0, 1] - mu_s[0, 0]) * inf1
            mu2 = mu_s[1, 0] + (mu_s[1, 1] - mu_s[1, 0]) * inf2
        else:
            fa_max = fa_min = band_fa
        with np.errstate(invalid="ignore"):
            lo = np.fmax((fa_max - g1 - mu1 * normal[0]) / k, (fa_max + g2 - mu2 * normal[1]) / k)
            hi = np.fmin((fa_min - g1 + mu1 * normal[0]) / k, (fa_min + g2 + mu2 * normal[1]) / k)
        lo = np.nanmax(lo, axis=1)
        hi = np.nanmin(hi, axis=1)
        ext = x0[:, 1] - x0[:, 0]
        ok = lo <= hi
        margin = 1e-3 * np.where(ok, hi - lo, 0.0)
        target = np.where(ok, np.clip(ext, lo + margin, hi - margin), ext)
        shift = 0.5 * (target - ext)
        x0[:, 0] -= shift
        x0[:, 1] += shift
        return x0

    def simulate_positions(self, params: Sequence[RobotParams | None], offsets: Sequence[float],
                           ext_offsets: Sequence[float], starts: Sequence[np.ndarray | None] | None = None) -> np.ndarray:
        """Predicted measured positions at every sample: (runs, 2 n), back then front; NaN for rejected runs.

        ``starts`` optionally gives, per run, the rest positions (S, 2) to start from
        instead of the measured ones.
        """
        rest_positions = starts
        runs = len(params)
        n = self.index.size
        out = np.full((runs, 2 * n), np.nan)
        members = [r for r, p in enumerate(params) if p is not None]
        per_call = max(1, self.max_runs_per_call // self.n_seg)
        t0 = float(self.inputs.t_s[0])
        t_cut, t_idx = self.t[self.cuts], self.t[self.index]
        for first in range(0, len(members), per_call):
            chunk = members[first:first + per_call]
            windows, x0s, interp = [], [], []
            for r in chunk:
                offset = float(offsets[r])
                first_steps = np.round((t_cut + offset - t0) / self.ts).astype(int)
                seg_windows, band_fa, band_inf, extremes = self._all_windows(first_steps)
                windows += seg_windows
                x0s.append(self._starts(params[r], band_fa, band_inf, float(ext_offsets[r]),
                                        None if rest_positions is None else rest_positions[r], extremes))
                pos = (t_idx + offset - t0) / self.ts - first_steps[self.seg_of]
                il = np.clip(np.floor(pos).astype(int), 0, self.length - 2)
                interp.append((il, pos - il))
            batch = simulate_batch([params[r] for r in chunk for _ in range(self.n_seg)], windows,
                                   x0=np.concatenate(x0s), options=self.simulation)
            self.n_simulations += len(chunk) * self.n_seg
            states = batch.states.reshape(len(chunk), self.n_seg, self.length, 4)
            for i, r in enumerate(chunk):
                il, frac = interp[i]
                for col in (0, 1):
                    a = states[i, self.seg_of, il, col]
                    b = states[i, self.seg_of, il + 1, col]
                    out[r, col * n:(col + 1) * n] = a + frac * (b - a)
                out[r, n:] += float(ext_offsets[r])
        return out

    def residuals(self, params: Sequence[RobotParams | None], offsets: Sequence[float],
                  ext_offsets: Sequence[float], starts: Sequence[np.ndarray | None] | None = None) -> np.ndarray:
        """Predicted minus measured positions, (runs, 2 n); 0 at missing samples."""
        predicted = self.simulate_positions(params, offsets, ext_offsets, starts)
        res = np.where(self.valid, predicted - self.obs, 0.0)
        bad = ~np.isfinite(res).all(axis=1)
        res[bad] = np.where(self.valid, REJECTED_RESIDUAL_M, 0.0)
        return res
