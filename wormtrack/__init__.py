"""wormtrack: numbers out of videos of a friction-controlled crawling robot.

The modules follow the pipeline, video -> track -> strides -> report, and
model -> simulate -> fit:

errors     WormtrackError, InputError (a ValueError), VideoError (an OSError)
outputs    atomic writes, provenance metadata
video      probe_video, iter_frames (decoding in its own thread), write_video (H.264)
calibrate  Calibration (scale, checkerboard, ArUco marker, known length, line perspective),
           the one scale rule (choose_scale, resolve_scale), travel axis
lens       CameraModel, calibrate_camera: lens distortion, undistorted points
track      ColorModel, TrackConfig, track_targets: colour targets with sub-pixel edges
fiducials  ArUco/AprilTag dictionaries by name, detect_tags, track_tags: tags as targets and scale
acquire    acquire_video: which objects are the targets (moving, compact, distinct) and their colour
follow     FollowConfig, follow_seeds: any object seeded by a point, by its appearance
strides    segment_strides: strides from the casings' stick/slip; stride_table_from_schedule
analyze    analyze_video: casings -> calibrated trajectories, strides, summary
report     load_manifest, run_report: many experiments -> surface table (process pool or Dask)
model      RobotParams, state-space matrices, friction block, controllability
gait       actuation schedules: section-5 feedforward, table-1 gait, sampled inputs
simulate   simulate, simulate_batch -> SimResult; phase, frequency and convention sweeps
fit        fit_model -> FitResult: model identification by stride-wise multiple shooting
incline    tilt test (mu_s), slide test (mu_k), multi-tilt scale fit, spring scale
synth      ground-truthed videos of the robot rendered from the simulator
mcap_io    MCAP in and out: pressure logs (ROS 2, JSON), Foxglove-ready results
plots      figure-7 style plots of simulations and sweeps
cli        the ``wormtrack`` command line

The names below are importable from the package itself (``wt.analyze_video``);
they load their module on first use, so ``import wormtrack`` stays quick.

References
----------
Ge, Calderón, Chang, Pérez-Arancibia, "An earthworm-inspired friction-controlled soft
robot capable of bidirectional locomotion", Bioinspir. Biomim. 14 036004 (2019).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "errors": ("WormtrackError", "InputError", "VideoError"),
    "video": ("VideoInfo", "probe_video", "iter_frames", "read_frames", "write_video"),
    "calibrate": ("Calibration", "ScaleSources", "choose_scale", "resolve_scale", "estimate_travel_axis", "fit_line_perspective"),
    "lens": ("CameraModel", "calibrate_camera", "load_camera"),
    "track": ("ColorModel", "TrackConfig", "track_targets"),
    "fiducials": ("TagTrackConfig", "track_tags", "detect_tags", "resolve_dictionary"),
    "acquire": ("AcquireConfig", "Acquisition", "acquire_video"),
    "follow": ("FollowConfig", "follow_seeds", "read_tracker_marks"),
    "strides": ("STRIDE_COLUMNS", "segment_strides", "stride_table_from_schedule", "summarize_strides"),
    "analyze": ("AnalysisConfig", "Analysis", "analyze_video", "save_analysis"),
    "report": ("load_manifest", "run_report", "Report"),
    "model": ("RobotParams", "state_matrices", "controllability"),
    "gait": ("ActuationInputs", "Table1Gait", "feedforward_inputs", "sampled_inputs", "pressure_inputs"),
    "simulate": (
        "SimOptions", "SimResult", "simulate", "simulate_batch", "phase_sweep", "frequency_sweep", "convention_sweep",
    ),
    "fit": ("FitOptions", "FitResult", "fit_model"),
    "incline": (
        "analyze_tilt", "analyze_slide", "fit_multi_tilt", "kinetic_from_force", "detect_board_angle", "summarize_trials",
    ),
    "synth": ("simulate_crawl", "simulate_tilt", "simulate_slide", "render_experiment", "make_samples", "SURFACES"),
    "mcap_io": ("mcap_info", "read_channel", "load_pressure_log", "save_pressure_log", "save_results_mcap"),
}
_HOME = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_HOME]


def __getattr__(name: str):
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'wormtrack' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"wormtrack.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
