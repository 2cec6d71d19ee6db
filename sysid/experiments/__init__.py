"""Experiments: the identify pipeline behind the CLI, the paper's protocol, and the parallel sweep runner."""
