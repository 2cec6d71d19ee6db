"""Experiments: the pipelines over the library.

* :mod:`~sysid.experiments.identify` — ``sysid identify`` (data → identifiers → diagnostics → report) and
  ``sysid report`` (the diagnostics and report of a finished run again); options checked before any work;
* :mod:`~sysid.experiments.run_dir` — the run directory: every path, the config, the manifest, the lock, and
  writing a run as one transaction (:class:`~sysid.experiments.run_dir.RunDir`);
* :mod:`~sysid.experiments.defaults` — each robot's default data;
* :mod:`~sysid.experiments.paper`, :mod:`~sysid.experiments.reproduce` — the paper's protocol and its
  reproduction;
* :mod:`~sysid.experiments.sweep` — the resumable parallel runner of independent fits (local processes or
  Dask), its log and CSV in :mod:`~sysid.experiments.sweep_results`.
"""
