"""wormtrack: numbers out of videos of a friction-controlled crawling robot.

The modules follow the pipeline, video -> track -> strides -> report, and
model -> simulate -> fit:

errors     WormtrackError, InputError (a ValueError), VideoError (an OSError), OutputError,
           TruncatedVideoWarning
outputs    atomic writes, provenance metadata
schema     every table's columns, require_columns
video      probe_video, iter_frames (decoding in its own thread); frames (Frame, LazyImage),
           timebase (timestamp repair, frame rates), video_write (write_video, H.264)
calibrate  Calibration, the one scale rule (choose_scale, resolve_scale); plane (markers,
           checkerboards, homographies), travel_axis (travel axis, line perspective)
lens       CameraModel, calibrate_camera: lens distortion, undistorted points
blobs      ColorModel, soft weights, detect_blobs: colour blobs with sub-pixel edges
lighting   the scene's light against the first frame, measured on the background (colour under changing light)
linking    the frame-to-frame tracker, assign_min_cost
track      TrackConfig, track_targets, save_tracks: colour targets, tags or seeds
fiducials  ArUco/AprilTag dictionaries by name, detect_tags, track_tags: tags as targets and scale
acquire    acquire_video: which objects are the targets (moving, compact, distinct) and their colour
follow     FollowConfig, follow_seeds: any object seeded by a point, by its appearance
           seed_object (the object under a seed, its centre and cue), peaks (correlation peaks),
           marks (Tracker's hand marks, the seeded tracker's reference)
strides    segment_strides: strides from the casings' stick/slip; stride_table_from_schedule
sidecar    load_sidecar: the settings in VIDEO.json beside a video
casings    the casings' length, perspective from it, the travel-axis check
analyze    analyze_video: casings -> calibrated trajectories, strides, summary
anchors    anchor_positions, analyze_gait: stance and swing of N anchors, gait cycles
analyze_anchors  analyze_anchors: feet, tags or segments of any crawler -> gait
report     load_manifest, run_report, save_report: many experiments -> surface table
cluster    dask_map: any function over many items on a Dask distributed cluster
model      RobotParams, state-space matrices, friction block, controllability
gait       actuation schedules: section-5 feedforward, table-1 gait, sampled inputs
simulate   simulate, simulate_batch -> SimResult
sweeps     phase, frequency and convention sweeps (figure 7), here or on a Dask cluster
fit        fit_model -> FitResult: model identification by stride-wise multiple shooting
incline    tilt test (mu_s), slide test (mu_k), multi-tilt scale fit, spring scale
synth      ground-truthed videos of the robot (and of N-anchor crawlers, with light fields) from the simulator
mcap_io    MCAP in and out: pressure logs (ROS 2, JSON), Foxglove-ready results
plots      every plot, built without pyplot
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
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_EXPORTS = {
    "errors": ("WormtrackError", "InputError", "VideoError", "OutputError", "TruncatedVideoWarning"),
    "video": ("VideoInfo", "probe_video", "iter_frames", "read_frames", "write_video"),
    "calibrate": ("Calibration", "ScaleSources", "choose_scale", "resolve_scale", "estimate_travel_axis", "fit_line_perspective"),
    "lens": ("CameraModel", "calibrate_camera", "load_camera"),
    "track": ("ColorModel", "TrackConfig", "track_targets", "save_tracks"),
    "fiducials": ("TagTrackConfig", "track_tags", "detect_tags", "resolve_dictionary"),
    "acquire": ("AcquireConfig", "Acquisition", "acquire_video"),
    "follow": ("FollowConfig", "follow_seeds", "read_tracker_marks"),
    "strides": ("STRIDE_COLUMNS", "segment_strides", "stride_table_from_schedule", "summarize_strides"),
    "analyze": ("AnalysisConfig", "Analysis", "analyze_video", "save_analysis"),
    "anchors": ("GaitConfig", "Gait", "anchor_positions", "analyze_gait"),
    "analyze_anchors": ("AnchorConfig", "AnchorAnalysis", "analyze_anchors", "save_anchor_analysis"),
    "report": ("load_manifest", "ReportConfig", "run_report", "save_report", "Report"),
    "model": ("RobotParams", "state_matrices", "controllability"),
    "gait": ("ActuationInputs", "Table1Gait", "feedforward_inputs", "sampled_inputs", "pressure_inputs"),
    "simulate": ("SimOptions", "SimResult", "simulate", "simulate_batch"),
    "sweeps": ("phase_sweep", "frequency_sweep", "convention_sweep"),
    "fit": ("FitOptions", "FitResult", "fit_model", "save_fit"),
    "incline": (
        "TiltConfig", "SlideConfig", "analyze_tilt", "analyze_slide", "fit_multi_tilt", "kinetic_from_force", "detect_board_angle", "summarize_trials",
    ),
    "synth": ("simulate_crawl", "simulate_tilt", "simulate_slide", "render_experiment", "make_samples", "SURFACES"),
    "mcap_io": ("mcap_info", "read_channel", "load_pressure_log", "save_pressure_log", "save_results_mcap"),
}

# What IDEs and type checkers see (``X as X`` marks an explicit re-export, for checkers
# in strict mode); at run time __getattr__ below imports each name on first use.
if TYPE_CHECKING:
    from wormtrack.errors import (
        WormtrackError as WormtrackError, InputError as InputError, VideoError as VideoError,
        OutputError as OutputError, TruncatedVideoWarning as TruncatedVideoWarning,
    )
    from wormtrack.video import (
        VideoInfo as VideoInfo, probe_video as probe_video, iter_frames as iter_frames, read_frames as read_frames,
        write_video as write_video,
    )
    from wormtrack.calibrate import (
        Calibration as Calibration, ScaleSources as ScaleSources, choose_scale as choose_scale,
        resolve_scale as resolve_scale, estimate_travel_axis as estimate_travel_axis,
        fit_line_perspective as fit_line_perspective,
    )
    from wormtrack.lens import (
        CameraModel as CameraModel, calibrate_camera as calibrate_camera, load_camera as load_camera,
    )
    from wormtrack.track import (
        ColorModel as ColorModel, TrackConfig as TrackConfig, track_targets as track_targets, save_tracks as save_tracks,
    )
    from wormtrack.fiducials import (
        TagTrackConfig as TagTrackConfig, track_tags as track_tags, detect_tags as detect_tags,
        resolve_dictionary as resolve_dictionary,
    )
    from wormtrack.acquire import (
        AcquireConfig as AcquireConfig, Acquisition as Acquisition, acquire_video as acquire_video,
    )
    from wormtrack.follow import (
        FollowConfig as FollowConfig, follow_seeds as follow_seeds, read_tracker_marks as read_tracker_marks,
    )
    from wormtrack.strides import (
        STRIDE_COLUMNS as STRIDE_COLUMNS, segment_strides as segment_strides,
        stride_table_from_schedule as stride_table_from_schedule, summarize_strides as summarize_strides,
    )
    from wormtrack.analyze import (
        AnalysisConfig as AnalysisConfig, Analysis as Analysis, analyze_video as analyze_video,
        save_analysis as save_analysis,
    )
    from wormtrack.anchors import (
        GaitConfig as GaitConfig, Gait as Gait, anchor_positions as anchor_positions, analyze_gait as analyze_gait,
    )
    from wormtrack.analyze_anchors import (
        AnchorConfig as AnchorConfig, AnchorAnalysis as AnchorAnalysis, analyze_anchors as analyze_anchors,
        save_anchor_analysis as save_anchor_analysis,
    )
    from wormtrack.report import (
        load_manifest as load_manifest, ReportConfig as ReportConfig, run_report as run_report,
        save_report as save_report, Report as Report,
    )
    from wormtrack.model import (
        RobotParams as RobotParams, state_matrices as state_matrices, controllability as controllability,
    )
    from wormtrack.gait import (
        ActuationInputs as ActuationInputs, Table1Gait as Table1Gait, feedforward_inputs as feedforward_inputs,
        sampled_inputs as sampled_inputs, pressure_inputs as pressure_inputs,
    )
    from wormtrack.simulate import (
        SimOptions as SimOptions, SimResult as SimResult, simulate as simulate, simulate_batch as simulate_batch,
    )
    from wormtrack.sweeps import (
        phase_sweep as phase_sweep, frequency_sweep as frequency_sweep, convention_sweep as convention_sweep,
    )
    from wormtrack.fit import FitOptions as FitOptions, FitResult as FitResult, fit_model as fit_model, save_fit as save_fit
    from wormtrack.incline import (
        TiltConfig as TiltConfig, SlideConfig as SlideConfig, analyze_tilt as analyze_tilt, analyze_slide as analyze_slide, fit_multi_tilt as fit_multi_tilt,
        kinetic_from_force as kinetic_from_force, detect_board_angle as detect_board_angle,
        summarize_trials as summarize_trials,
    )
    from wormtrack.synth import (
        simulate_crawl as simulate_crawl, simulate_tilt as simulate_tilt, simulate_slide as simulate_slide,
        render_experiment as render_experiment, make_samples as make_samples, SURFACES as SURFACES,
    )
    from wormtrack.mcap_io import (
        mcap_info as mcap_info, read_channel as read_channel, load_pressure_log as load_pressure_log,
        save_pressure_log as save_pressure_log, save_results_mcap as save_results_mcap,
    )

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
