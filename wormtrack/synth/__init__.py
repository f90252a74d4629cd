"""Synthetic experiments: ground-truthed videos of the robot, rendered from the simulator.

scene        SurfacePreset / SURFACES, RobotGeometry, Scene, CameraConfig, RenderConfig
render       FrameRenderer (analytic box-filter coverage in the board frame), Pose
experiments  simulate_crawl / simulate_tilt / simulate_slide -> SceneMotion;
             render_experiment -> VIDEO.mp4 + VIDEO.json, _truth.csv, _strides.csv,
             _pressures.csv, _pressures.mcap; SAMPLES / make_samples (datasets/samples)
robot        SAMPLE_ROBOT / SAMPLE_GAIT (the samples' robot), robot_params, sample_gait;
             gait_performance, surface_speeds; friction_sweep, choose_friction,
             tune_surface_friction (the presets)

The samples' robot: the paper's model with the settings it leaves open chosen so that
the anchors hold (figure 11) and the speeds approach table 2 (``SAMPLE_ROBOT``: k 545
N/m; ``SAMPLE_GAIT``: central lag 0.5 s, anchors 0.1 s, front anchor 0.3 s;
``SAMPLE_PHASES_S``: phases 3 and 4 last 0.6 and 0.9 s). HDPE's friction is the
measured one; elsewhere the deflated casing's coefficient and the kinetic ratio are
tuned (``tune_surface_friction``) with the anchors' slip at most 18 % of the stride
(``SAMPLE_MAX_SLIP_FRACTION``; as the schedule counts it and as the report measures it)
and the silicone's grip at most its measured 1.0 (``SAMPLE_MAX_MU``):

    surface    mu_s high/low, mu_k/mu_s  period  simulated  table 2      slip / stride
    hdpe fwd   1.0/0.13, 0.75            3.0 s   0.00892    0.0089 m/s   4 %
    hdpe bwd   same                      3.0 s   0.00776    0.0070       15 %  (not reached)
    benchtop   1.0/0.75, 0.75            3.5 s   0.00671    0.0067       5 %
    wood       1.0/0.98, 1.0             3.0 s   0.00572    0.0038       17 %  (not reached)
    foam       1.0/0.97, 1.0             3.0 s   0.00603    0.0054       13 %  (not reached)
    aluminium  1.0/0.90, 0.75            3.5 s   0.00585    0.0058       15 %

With anchors that hold and that grip the model cannot go slower than about 5.7 mm/s at
3.0 s strides: the stride is the spring's swing less what the free casing's friction
holds back, and that friction cannot exceed what an anchor grips; foam stays one step
above, or the foam -> HDPE sample's anchors slip 20 % (``benchmarks/sweep_samples.py``).
``surface_speeds()`` recomputes the table.
"""

from wormtrack.synth.experiments import *  # noqa: F401,F403
from wormtrack.synth.render import *  # noqa: F401,F403
from wormtrack.synth.robot import *  # noqa: F401,F403
from wormtrack.synth.scene import *  # noqa: F401,F403
