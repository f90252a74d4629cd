"""Accuracy of ``wormtrack track`` on real clips with hand marks, seeded and automatic.

Every case is a real clip whose objects a person marked frame by frame (Tracker's
``*_groundtruth.csv``, read by :func:`wormtrack.follow.read_tracker_marks`, which moves
the marks to OpenCV's pixel centres: Tracker's values minus 0.5 px; two-carts' marks
are already rescaled to the mp4's 656 px width in ``x_px``). Each clip is tracked

- ``seeded``: from the first hand mark of every object (``--seed``), as a Tracker user
  clicks on the object in the first frame;
- in each automatic mode the case lists (``--color auto`` / ``yellow``), the targets
  paired with the marked objects by the smallest mean distance;

and compared with the marks:

- ``rmse_px``: 2-D RMSE over the marked frames where the target was tracked;
- ``tracked``: the fraction of marked frames tracked (``ok = 1``);
- ``mark_noise_px``: the marks' own scatter (:func:`wormtrack.follow.estimate_mark_noise`,
  the residual of a constant-acceleration fit), and ``mark_noise_cv_px`` that of a
  constant-velocity fit (the balls roll at nearly constant speed, but slow down);
- ``goal_px`` = max(1.5, 2 x ``mark_noise_px``) and ``within_goal`` (tracked in every
  marked frame and ``rmse_px <= goal_px``).

More clips: add a :class:`Case` to ``CASES`` (a tag clip: an automatic mode such as
``{"tag:36h11": {"n_targets": ...}}`` with the settings tag tracking takes).

    python benchmarks/accuracy_real.py [--only NAME ...] [--json FILE]

Accuracy only, no timing: figures are the same on any machine.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from wormtrack.errors import WormtrackError
from wormtrack.follow import estimate_mark_noise, read_tracker_marks
from wormtrack.outputs import provenance, save_json
from wormtrack.track import TrackConfig, track_targets

REPO_ROOT = Path(__file__).resolve().parents[1]
REALDATA = REPO_ROOT.parent / "shared" / "realdata"


@dataclass(frozen=True)
class Case:
    """One clip with hand marks.

    Attributes
    ----------
    name : str
        The clip's stem: ``FOLDER/NAME.mp4`` and ``FOLDER/NAME_groundtruth.csv``.
    folder : str
        Folder under the real-data directory.
    automatic : dict
        Label -> :class:`TrackConfig` keyword arguments of each automatic mode.
    x_column : str
        Column of the marks' x in the video's pixels.
    """

    name: str
    folder: str = "tracker-osp"
    automatic: dict = field(default_factory=dict)
    x_column: str = "x_px"


CASES = [
    Case("uniform-motion-ball-slow", automatic={"color auto": {"n_targets": 1, "color": "auto"}}),
    Case("uniform-motion-ball-fast", automatic={"color auto": {"n_targets": 1, "color": "auto"}}),
    Case(
        "two-carts",
        automatic={"color yellow": {"n_targets": 2, "color": "yellow"}, "color auto": {"n_targets": 2, "color": "auto"}},
    ),
]


def _pair(tracks: pd.DataFrame, marks: pd.DataFrame, names: list[str]) -> dict[str, int]:
    """Mark track -> target, by the smallest mean distance over shared frames."""
    targets = sorted(tracks.target.unique())
    cost = np.full((len(names), len(targets)), 1e9)
    for i, name in enumerate(names):
        own = marks[marks.track == name]
        for j, target in enumerate(targets):
            merged = own.merge(tracks[(tracks.target == target) & (tracks.ok == 1)], on="frame", suffixes=("_mark", ""))
            if len(merged):
                cost[i, j] = float(np.hypot(merged.x_px - merged.x_px_mark, merged.y_px - merged.y_px_mark).mean())
    rows, cols = linear_sum_assignment(cost)
    return {names[i]: int(targets[j]) for i, j in zip(rows, cols)}


def _score(tracks: pd.DataFrame | None, marks: pd.DataFrame, pairing: dict[str, int]) -> list[dict]:
    out = []
    for name in sorted(marks.track.unique()):
        own = marks[marks.track == name].sort_values("frame")
        noise = estimate_mark_noise(own)
        frames = own.frame.to_numpy(float)
        cv_var = sum(
            float(r @ r) / (len(r) - 2) for r in (own[c].to_numpy() - np.polyval(np.polyfit(frames, own[c], 1), frames) for c in ("x_px", "y_px"))
        )
        row = {"object": name, "marks": int(len(own)), "mark_noise_px": round(noise, 3), "mark_noise_cv_px": round(float(np.sqrt(cv_var)), 3)}
        row["goal_px"] = round(max(1.5, 2 * noise), 3)
        target = pairing.get(name)
        if tracks is None or target is None:
            row.update(rmse_px=None, tracked=0.0, within_goal=False)
        else:
            merged = own.merge(tracks[tracks.target == target], on="frame", suffixes=("_mark", ""), how="left")
            seen = merged.ok.fillna(0).to_numpy() == 1
            error = np.hypot(merged.x_px - merged.x_px_mark, merged.y_px - merged.y_px_mark).to_numpy()[seen]
            rmse = float(np.sqrt(np.mean(error**2))) if seen.any() else None
            row.update(rmse_px=None if rmse is None else round(rmse, 3), tracked=round(float(seen.mean()), 3))
            row["within_goal"] = bool(seen.all() and rmse is not None and rmse <= row["goal_px"])
        out.append(row)
    return out


def measure(case: Case, realdata: Path = REALDATA) -> list[dict]:
    """Rows (one per mode and marked object) for one case."""
    folder = realdata / case.folder
    video = folder / f"{case.name}.mp4"
    marks = read_tracker_marks(folder / f"{case.name}_groundtruth.csv", x_column=case.x_column)
    names = sorted(marks.track.unique())
    seeds = [tuple(marks[marks.track == n].sort_values("frame").iloc[0][["x_px", "y_px"]]) for n in names]
    first = int(marks.frame.min())
    modes = {"seeded": {"seeds": seeds, "seed_frame": first}, **case.automatic}
    rows = []
    for mode, settings in modes.items():
        error = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                tracks = track_targets(video, TrackConfig(**settings), progress=False)
            except WormtrackError as problem:
                tracks, error = None, str(problem)
        pairing = {n: k for k, n in enumerate(names)} if mode == "seeded" else (_pair(tracks, marks, names) if tracks is not None else {})
        for row in _score(tracks, marks, pairing):
            rows.append({"clip": case.name, "mode": mode, **row, **({"error": error} if error else {})})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", nargs="+", metavar="NAME", help="only these clips")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the rows as JSON")
    args = parser.parse_args(argv)
    cases = [c for c in CASES if not args.only or c.name in args.only]
    rows = [row for case in cases for row in measure(case)]
    table = pd.DataFrame(rows)
    columns = ["clip", "mode", "object", "marks", "rmse_px", "tracked", "mark_noise_px", "mark_noise_cv_px", "goal_px", "within_goal"]
    print(table[columns].to_string(index=False))
    seeded = table[table["mode"] == "seeded"]
    print(f"\nseeded within goal: {int(seeded.within_goal.sum())}/{len(seeded)}")
    if args.json:
        save_json(args.json, {"provenance": provenance(settings={"only": args.only}), "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
