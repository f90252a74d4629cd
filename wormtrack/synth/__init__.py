"""Synthetic experiments: ground-truthed videos of the robot, rendered from the simulator.

scene        SurfacePreset / SURFACES, RobotGeometry, Scene, CameraConfig, RenderConfig
render       FrameRenderer (analytic box-filter coverage in the board frame), Pose
experiments  simulate_crawl / simulate_tilt / simulate_slide -> SceneMotion;
             render_experiment -> VIDEO.mp4 + VIDEO.json, _truth.csv, _strides.csv,
             _pressures.csv, _pressures.mcap; SAMPLES / make_samples (datasets/samples)

Friction presets and the speeds they give (table-1 gait, lag 0.1 s, switch at half the
threshold, ZOH + clamp, 10 strides; ``surface_speeds()`` recomputes this table):

    surface    mu_s high/low (front)  period  simulated  table 2
    hdpe fwd   0.26/0.13 (0.46/0.13)  3.0 s   0.00885    0.0089 m/s
    hdpe bwd   same                   3.0 s   0.00694    0.0070
    benchtop   0.435/0.20             3.5 s   0.00670    0.0067
    wood       0.435/0.35             3.0 s   0.00383    0.0038
    foam       0.39/0.25              3.0 s   0.00535    0.0054
    aluminium  0.45/0.25              3.5 s   0.00583    0.0058
    foam+hdpe  per anchor and side    3.5 s   0.00750    0.0058  (not tuned)
    hdpe 7.5°  0.95/0.31 (sample)     3.0 s   0.00619    0.0061

With the level HDPE preset the robot slides down the 7.5° slope (-0.025 m/s): one
friction set of this model cannot give both the level and the incline speeds of the
paper, so the incline sample carries its own coefficients (recorded in its sidecar).
"""

from wormtrack.synth.experiments import *  # noqa: F401,F403
from wormtrack.synth.render import *  # noqa: F401,F403
from wormtrack.synth.scene import *  # noqa: F401,F403
