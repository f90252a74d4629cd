"""wormtrack: numbers out of videos of a friction-controlled crawling robot.

The modules follow the pipeline (video -> track -> strides -> report;
model -> simulate -> fit):

errors     WormtrackError, InputError, VideoError
outputs    atomic writes, provenance metadata
model      RobotParams, state-space matrices, friction block, controllability
gait       actuation schedules: section-5 feedforward, table-1 gait, sampled inputs
simulate   simulate(), simulate_batch() -> SimResult
cli        ``wormtrack`` command line

References
----------
Ge, Calderón, Chang, Pérez-Arancibia, "An earthworm-inspired friction-controlled soft
robot capable of bidirectional locomotion", Bioinspir. Biomim. 14 036004 (2019).
"""

__version__ = "0.1.0"
