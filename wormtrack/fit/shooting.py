"""Stride-wise multiple shooting: simulate every segment of the record from its rest.

Each segment runs from the middle of one rest to the middle of the next (the last
one to the end of the record). It starts from the measured positions of that
rest with zero velocities and is compared with the measured positions until the
next cut, so simulation errors cannot pile up over strides. All segments of many
parameter sets run in one :func:`~wormtrack.simulate.simulate_segments` call, which
reads each segment only at the video's samples.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd

from wormtrack.gait import ActuationInputs
from wormtrack.model import RobotParams
from wormtrack.simulate import SimOptions, rest_terms, simulate_segments

__all__ = ["ShootingProblem"]

REJECTED_RESIDUAL_M = 1.0
"""Residual given to every sample of a parameter set the model rejects (invalid RobotParams)."""


def _band_points(band_fa: np.ndarray, band_inf: np.ndarray) -> tuple[np.ndarray, ...]:
    """The points of each segment's stick band that bound its starting extension.

    Returns ``(fa_max, fa_min, inf1, inf2)``, each (S, P). With on/off anchors these are
    the largest and smallest force in each of the four anchor states (P = 4, NaN
    where a state does not occur): the bounds rise with fa at fixed friction, and
    rounding keeps that order, so the extreme over the steps of one state is the
    bound at that state's extreme force, exactly. With an anchor partly inflated
    somewhere, every step of the band (P = band width).
    """
    live = np.isfinite(band_fa)
    inf = band_inf[live]
    if not np.all((inf == 0.0) | (inf == 1.0)):
        return band_fa, band_fa, band_inf[:, :, 0], band_inf[:, :, 1]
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


def _stack_padded(parts: Sequence[np.ndarray]) -> np.ndarray:
    """Stack (S, P_i) arrays into (C, S, max P), NaN-padded (the bound ignores NaN points)."""
    width = max(p.shape[1] for p in parts)
    out = np.full((len(parts), parts[0].shape[0], width), np.nan)
    for i, p in enumerate(parts):
        out[i, :, :p.shape[1]] = p
    return out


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
        self.segment_bounds = np.concatenate([[0], np.cumsum(self.ends - self.cuts)])
        self.n_simulations = 0
        self._bands: dict[bytes, tuple[np.ndarray, ...]] = {}

    def segment_of_residual(self) -> np.ndarray:
        """Segment of each residual (both casings), shape (2 n,)."""
        return np.concatenate([self.seg_of, self.seg_of])

    def _band(self, first_steps: np.ndarray) -> tuple[np.ndarray, ...]:
        """:func:`_band_points` of the segments starting at input steps ``first_steps`` (S,).

        Cached: the candidates of a search mostly share their time offset.
        """
        key = first_steps.tobytes()
        cached = self._bands.get(key)
        if cached is None:
            inp = self.inputs
            band = np.clip(first_steps[:, None] + np.arange(self.band_width), 0, len(inp.t_s) - 1)
            live = np.arange(self.band_width)[None, :] < self.band_len[:, None]
            cached = _band_points(np.where(live, inp.fa_n[band], np.nan), inp.inflated[band])
            if len(self._bands) > 4096:
                self._bands.clear()
            self._bands[key] = cached
        return cached

    def _starts(self, params: Sequence[RobotParams], bands: Sequence[tuple[np.ndarray, ...]], e0: np.ndarray,
                positions: np.ndarray) -> np.ndarray:
        """Starting states (C, S, 4) of every segment of each candidate, moved into its stick band.

        ``bands`` holds each candidate's :meth:`_band`, ``e0`` (C,) its extension offset and
        ``positions`` (C, S, 2) the rest positions it starts from.
        """
        x0 = np.broadcast_to(self.x0, (len(params),) + self.x0.shape).copy()
        x0[:, :, :2] = positions
        x0[:, :, 1] -= e0[:, None]
        mu_s, normal, g1, g2, k = rest_terms(params)
        k = np.maximum(k, 1e-12)
        if all(b is bands[0] for b in bands):  # the usual case: one time offset for the whole batch
            fa_max, fa_min, inf1, inf2 = (np.broadcast_to(b, (len(bands),) + b.shape) for b in bands[0])
        else:
            fa_max, fa_min, inf1, inf2 = (_stack_padded([b[i] for b in bands]) for i in range(4))

        def col(values: np.ndarray) -> np.ndarray:  # one value per candidate, against its (S, P) points
            return values[:, None, None]

        mu1 = col(mu_s[:, 0, 0]) + col(mu_s[:, 0, 1] - mu_s[:, 0, 0]) * inf1
        mu2 = col(mu_s[:, 1, 0]) + col(mu_s[:, 1, 1] - mu_s[:, 1, 0]) * inf2
        # fn1 = k e - fa + g1 and fn2 = -k e + fa + g2 (eq. 8 at rest) must stay within their static bands.
        with np.errstate(invalid="ignore"):
            lo = np.fmax((fa_max - col(g1) - mu1 * col(normal[:, 0])) / col(k),
                         (fa_max + col(g2) - mu2 * col(normal[:, 1])) / col(k))
            hi = np.fmin((fa_min - col(g1) + mu1 * col(normal[:, 0])) / col(k),
                         (fa_min + col(g2) + mu2 * col(normal[:, 1])) / col(k))
        lo = np.nanmax(lo, axis=2)
        hi = np.nanmin(hi, axis=2)
        ext = x0[:, :, 1] - x0[:, :, 0]
        ok = lo <= hi
        margin = 1e-3 * np.where(ok, hi - lo, 0.0)
        target = np.where(ok, np.clip(ext, lo + margin, hi - margin), ext)
        shift = 0.5 * (target - ext)
        x0[:, :, 0] -= shift
        x0[:, :, 1] += shift
        return x0

    def simulate_positions(self, params: Sequence[RobotParams | None], offsets: Sequence[float],
                           ext_offsets: Sequence[float], starts: Sequence[np.ndarray | None] | None = None) -> np.ndarray:
        """Predicted measured positions at every sample: (runs, 2 n), back then front; NaN for rejected runs.

        ``starts`` optionally gives, per run, the rest positions (S, 2) to start from
        instead of the measured ones.
        """
        n = self.index.size
        out = np.full((len(params), 2 * n), np.nan)
        members = [r for r, p in enumerate(params) if p is not None]
        per_call = max(1, self.max_runs_per_call // self.n_seg)
        t0 = float(self.inputs.t_s[0])
        t_cut, t_idx = self.t[self.cuts], self.t[self.index]
        for first in range(0, len(members), per_call):
            chunk = members[first:first + per_call]
            models = [params[r] for r in chunk]
            offs = np.array([float(offsets[r]) for r in chunk])
            exts = np.array([float(ext_offsets[r]) for r in chunk])
            first_steps = np.round((t_cut[None, :] + offs[:, None] - t0) / self.ts).astype(np.int64)
            positions = np.stack([self.x0[:, :2] if starts is None or starts[r] is None else starts[r] for r in chunk])
            x0s = self._starts(models, [self._band(row) for row in first_steps], exts, positions)
            sample_steps = (t_idx[None, :] + offs[:, None] - t0) / self.ts
            predicted = simulate_segments(models, self.inputs, first_steps, x0s, sample_steps, self.segment_bounds,
                                          last_index=self.length - 1, options=self.simulation)
            self.n_simulations += len(chunk) * self.n_seg
            predicted[:, 1] += exts[:, None]
            out[chunk] = predicted.reshape(len(chunk), 2 * n)
        return out

    def residuals(self, params: Sequence[RobotParams | None], offsets: Sequence[float],
                  ext_offsets: Sequence[float], starts: Sequence[np.ndarray | None] | None = None) -> np.ndarray:
        """Predicted minus measured positions, (runs, 2 n); 0 at missing samples."""
        predicted = self.simulate_positions(params, offsets, ext_offsets, starts)
        res = np.where(self.valid, predicted - self.obs, 0.0)
        bad = ~np.isfinite(res).all(axis=1)
        res[bad] = np.where(self.valid, REJECTED_RESIDUAL_M, 0.0)
        return res
