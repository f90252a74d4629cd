"""Synthetic experiments: ground-truthed videos of the robot, rendered from the simulator."""

from wormtrack.synth.experiments import *  # noqa: F401,F403
from wormtrack.synth.render import *  # noqa: F401,F403
from wormtrack.synth.scene import *  # noqa: F401,F403
