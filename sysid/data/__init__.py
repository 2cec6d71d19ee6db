"""Data: the dataset format and the generators (characters, cartpole MPC, excitation, noise)."""

from sysid.data.dataset import FIELDS, Dataset, Trajectory

__all__ = ["Dataset", "Trajectory", "FIELDS"]
