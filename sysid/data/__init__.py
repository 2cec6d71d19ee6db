"""Data: the dataset format and its generators.

* :mod:`~sysid.data.dataset` — :class:`Dataset` (pandas, Parquet) and :class:`Trajectory`;
* :mod:`~sysid.data.characters` — handwritten characters for the reacher (UCI pen-tip data → IK → torques),
  the files read (and the UCI file downloaded) by :mod:`~sysid.data.character_files`;
* :mod:`~sysid.data.cartpole` — the paper's four cartpole task types, driven in closed loop by the MPC of
  :mod:`~sysid.data.cartpole_mpc` (CasADi + Ipopt: the model, the NLP, its solver cache);
* :mod:`~sysid.data.excitation` — finite Fourier series excitation for any fully actuated URDF;
* :mod:`~sysid.data.noise` — sensor noise with re-estimated velocities and accelerations;
* :mod:`~sysid.data.signals` — measured signals to identification data (uniform time, filtering, derivatives,
  rest), with the spectrum-based cutoff of :mod:`~sysid.data.cutoff`;
* :mod:`~sysid.data.logs` — measured logs (CSV, Parquet, ``.npz``, ROS bags, MCAP) and drives: :func:`import_logs`.

A new generator goes in its own module here and returns a :class:`Dataset`.
"""

from sysid.data.cartpole import TASK_NUMBERS, TASK_TYPES, generate_cartpole, generate_cartpole_trajectory
from sysid.data.character_files import download_uci_characters, read_delan_characters, read_uci_mat, read_uci_npz
from sysid.data.characters import characters_to_dataset, reference_split
from sysid.data.dataset import FIELDS, MEASURED_SPLIT, Dataset, Trajectory, parse_split
from sysid.data.excitation import generate_excitation
from sysid.data.logs import Drive, SignalOptions, import_logs
from sysid.data.noise import add_noise

__all__ = ["Dataset", "Trajectory", "FIELDS", "generate_cartpole", "generate_cartpole_trajectory", "TASK_TYPES",
           "TASK_NUMBERS", "characters_to_dataset", "read_uci_mat", "read_uci_npz", "read_delan_characters",
           "download_uci_characters", "reference_split", "generate_excitation", "add_noise", "import_logs", "Drive",
           "SignalOptions", "MEASURED_SPLIT", "parse_split"]
