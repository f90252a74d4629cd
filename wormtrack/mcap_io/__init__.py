"""MCAP in and out: actuator pressure logs, and results for Foxglove.

Labs record their pneumatic controllers with ROS 2 (``ros2 bag record``) or Foxglove,
in MCAP files. This package reads the three actuator pressures (front anchor, central
extensor, back anchor) and their references from such a recording, so that the fit
can use them and figure 9 of the paper (reference vs measured pressure) can be drawn,
and writes wormtrack's own results as MCAP so that one timeline shows the video
analysis next to the controller data.

read
    :func:`load_pressure_log` (MCAP file, split-bag folder or CSV -> one table in kPa),
    :func:`read_channel` (one numeric series), :func:`mcap_info` (channels, counts,
    time range).
write
    :func:`save_pressure_log` (ROS 2 ``sensor_msgs/msg/FluidPressure``, CDR),
    :func:`save_results_mcap` (JSON channels with JSON schemas, Foxglove-ready),
    :func:`export_pressures` (CSV + the figure-9-style PNG of
    :func:`wormtrack.plots.plot_pressures`).
scan
    The record-by-record walk both readers share.

Damaged files
    The reader walks the file record by record instead of trusting the summary
    section, so a recording cut short by a crash (no summary, no footer) or with a
    damaged chunk (CRC mismatch) still gives every message that can be read, with a
    warning saying how many were recovered; when the file's statistics record survives,
    its message count is checked against what was read. A file that does not start
    with the MCAP magic is an :class:`~wormtrack.errors.InputError`.

References
----------
Ge, Calderón, Chang, Pérez-Arancibia, Bioinspir. Biomim. 14 036004 (2019): section 6,
table 1 (reference pressures) and figure 9 (reference vs measured pressures).
MCAP format: https://mcap.dev/spec; ROS 2 ``sensor_msgs/msg/FluidPressure``
(``fluid_pressure`` in pascals).
"""

from __future__ import annotations

from wormtrack.mcap_io.read import (
    ACTUATORS,
    DEFAULT_TOPICS,
    REFERENCES,
    ChannelInfo,
    McapInfo,
    load_pressure_log,
    mcap_info,
    read_channel,
)
from wormtrack.mcap_io.write import FLUID_PRESSURE_MSGDEF, export_pressures, save_pressure_log, save_results_mcap

__all__ = [
    "ACTUATORS",
    "REFERENCES",
    "DEFAULT_TOPICS",
    "FLUID_PRESSURE_MSGDEF",
    "ChannelInfo",
    "McapInfo",
    "mcap_info",
    "read_channel",
    "load_pressure_log",
    "save_pressure_log",
    "save_results_mcap",
    "export_pressures",
]
