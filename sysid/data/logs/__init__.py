"""Measured logs: readers per format, the column convention, the drive model and the importer.

* :mod:`~sysid.data.logs.tables` — CSV, Parquet, ``.npz`` (and bags) to a DataFrame: :func:`read_table`;
* :mod:`~sysid.data.logs.bags` — ROS 1/2 bags and MCAP, ``sensor_msgs/JointState``: :func:`read_joint_states`;
* :mod:`~sysid.data.logs.columns` — which column is which signal (``t``, ``q_<joint>``, ``tau_<joint>``, ...);
* :mod:`~sysid.data.logs.drive` — :class:`Drive`, motor side to joint side (reductions, coupling, gains);
* :mod:`~sysid.data.logs.importer` — :func:`import_logs` (files -> :class:`~sysid.data.Dataset`) over the pure
  :func:`build_trajectory`;
* :mod:`~sysid.data.logs.output` — the dataset file: :func:`check_output` (before any work), :func:`write_dataset`.
"""

from sysid.data.logs.bags import read_joint_states
from sysid.data.logs.columns import parse_columns
from sysid.data.logs.drive import Drive, DriveError
from sysid.data.logs.importer import SignalOptions, build_trajectory, import_logs, read_log
from sysid.data.logs.output import check_output, import_inputs, write_dataset
from sysid.data.logs.tables import read_table

__all__ = ["import_logs", "build_trajectory", "read_log", "SignalOptions", "Drive", "DriveError", "read_table",
           "read_joint_states", "parse_columns", "check_output", "import_inputs", "write_dataset"]
