"""``sysid identify`` (data → identifiers → diagnostics → report) and ``sysid report``.

``sysid identify``: data → every identifier → diagnostics against the exact model → report; and
``sysid report``: the diagnostics and report of a finished run again.

What is written where, and how a run is written as one transaction, is :mod:`sysid.experiments.run_dir`'s.
Everything the options can get wrong is refused before any work (:func:`check_identify_options`).
"""

from __future__ import annotations

import inspect
import math
import numbers
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from sysid.errors import DatasetError, ModelError, SysidError
from sysid.experiments.run_dir import RunDir

#: the identifiers ``sysid identify`` fits by default: on generated data, and on measured data (where the
#: rigid-body + drive regressions are the baseline worth having; add networks with ``--models``).
DEFAULT_MODELS = ("delan", "ffnn", "lr")
MEASURED_MODELS = ("lr", "lr-consistent")

__all__ = ["run_identify", "IdentifyResult", "default_split", "report_from_run_dir", "run_diagnostics",
           "check_identify_options"]


@dataclass
class IdentifyResult:
    """What :func:`run_identify` produced: the run directory, the summary table, the report path.

    ``notes``: sentences the summary table cannot carry (a CAD prior with degenerate inertias,
    :func:`sysid.diagnostics.measured.nominal_notes`; a consistent fit held at its bounds,
    :func:`sysid.diagnostics.measured.fit_notes`; a model worse than a constant on a held-out joint,
    :func:`sysid.diagnostics.measured.constant_notes`), also in the report; first, a dataset that names another robot
    whose joints are this one's (:meth:`sysid.data.Dataset.robot_note`, not in the report).
    """

    run_dir: Path
    summary: pd.DataFrame
    report: Path
    notes: list[str] = field(default_factory=list)


def default_split(dataset: Any, test_kinds: list[str] | None = None, seed: int = 0,
                  split: str | None = None) -> tuple[Any, Any]:
    """``(train, test)``: the given kinds held out, else ``split``, else a default split.

    The given kinds held out; else ``split`` (:meth:`sysid.Dataset.split_spec`: ``tail:F``, ``traj:F`` or
    ``auto``), which measured data take by default (``auto``: the last 30 % of a single recording, else 30 % of
    the trajectories); else the reacher's reference split (:func:`sysid.data.characters.reference_split`); else a
    random 20 % of the trajectories.

    Raises:
        DatasetError: a held-out kind is absent, or nothing would be left to train on.
    """
    kinds = dataset.kinds
    if test_kinds:
        missing = [k for k in test_kinds if k not in kinds]
        if missing:
            raise DatasetError(f"held-out kinds {missing} not in the data (kinds: {kinds})")
        return dataset.exclude(test_kinds), dataset.select(kinds=test_kinds)
    if split is not None or dataset.measured:
        from sysid.data import MEASURED_SPLIT

        return dataset.split_spec(split or MEASURED_SPLIT, seed)
    from sysid.data.characters import has_reference_split, reference_split

    if dataset.meta["robot"] == "reacher" and has_reference_split(dataset):
        return reference_split(dataset)
    if dataset.n_trajectories < 2:
        raise DatasetError("the data hold one trajectory, and the default split holds out whole ones; hold out "
                           "its tail instead: split='tail:0.3' (sysid identify --split tail:0.3)")
    return dataset.split(test_fraction=0.2, seed=seed)


#: the networks' epochs when only a time budget is given (the budget ends training long before)
BUDGET_EPOCHS = 1_000_000


def check_identify_options(data: Path | None, epochs: int | None, time_budget: float | None = None,
                           seed: int = 0) -> None:
    """Refuse bad options before any work: ``epochs`` < 1, a time budget <= 0, a seed < 0, a missing ``data``.

    A ``data`` path that is a directory is refused as well.

    Raises:
        SysidError: with the option named.
    """
    from sysid.experiments.defaults import check_seed

    try:
        check_seed(seed)
    except DatasetError:
        raise SysidError(f"--seed must be a whole number from 0 to 2**64 - 1, got {seed!r}") from None
    if epochs is not None and (isinstance(epochs, bool) or not isinstance(epochs, numbers.Real)
                               or not math.isfinite(epochs) or int(epochs) != epochs or epochs < 1):
        raise SysidError(f"--epochs must be a whole number >= 1, got {epochs}")
    if time_budget is not None and (isinstance(time_budget, bool) or not isinstance(time_budget, numbers.Real)
                                    or not math.isfinite(time_budget) or time_budget <= 0):
        raise SysidError(f"--time-budget must be a positive number of seconds, got {time_budget}")
    if data is not None and Path(data).is_dir():
        raise DatasetError(f"{data} is a directory, not a dataset file (a .parquet from `sysid generate` or "
                           "`sysid import`)")
    if data is not None and not Path(data).is_file():
        raise DatasetError(f"dataset file not found: {data}")


def run_diagnostics(models: list[Any], test: Any, robot: Any, train: Any = None,
                    options: dict[str, Any] | None = None) -> dict[str, pd.DataFrame]:
    """The diagnostics tables of ``models`` on ``test``, with the summary.

    Simulated data: :func:`sysid.diagnostics.run_all` against the exact model, summarized by
    :func:`~sysid.diagnostics.summary_table`. Measured data (``test.meta["source"] == "measured"``):
    :func:`sysid.diagnostics.measured.run_measured` (the URDF's nominal model a baseline row, every check from
    the models themselves), summarized by :func:`~sysid.diagnostics.measured.measured_summary_table`; options
    of ``run_all`` that ``run_measured`` does not take (rollouts, thresholds) are then ignored.

    Args:
        models: the fitted models to diagnose.
        test: the evaluation :class:`sysid.data.Dataset`.
        robot: the :class:`sysid.Robot` the models were fitted for.
        train: optionally the training dataset (adds training rows to the torque table).
        options: keyword arguments of ``run_all`` or ``run_measured`` (e.g. a run config's ``"diagnostics"``).

    Raises:
        SysidError: an option neither takes.
    """
    from sysid.diagnostics import run_all, summary_table
    from sysid.diagnostics.measured import measured_summary_table, run_measured

    options = dict(options or {})
    skip = {"models", "dataset", "robot", "train"}
    known_all = set(inspect.signature(run_all).parameters) - skip
    known_measured = set(inspect.signature(run_measured).parameters) - skip
    unknown = sorted(set(options) - known_all - known_measured)
    if unknown:
        raise SysidError(f"unknown diagnostics option(s) {unknown}; known: {sorted(known_all | known_measured)}")
    if test.meta.get("source") == "measured":
        tables = run_measured(models, test, robot, train=train,
                              **{k: v for k, v in options.items() if k in known_measured})
        return {"summary": measured_summary_table(tables), **tables}
    tables = run_all(models, test, robot, train=train, **{k: v for k, v in options.items() if k in known_all})
    return {"summary": summary_table(tables), **tables}


def run_identify(robot: Any, data: Path | None = None, models: list[str] | None = None,
                 epochs: int | None = None, seed: int = 0, out: Path = Path("runs/run"),
                 test_kinds: list[str] | None = None, characters: Path | None = None, overwrite: bool = False,
                 progress: bool = False, console: Any = None, device: str = "cpu", split: str | None = None,
                 drive_options: dict[str, Any] | None = None, time_budget: float | None = None,
                 prior: str | None = None) -> IdentifyResult:
    """Identify ``robot`` with every model in ``models`` and write the run directory and report.

    The options are checked first (:func:`check_identify_options`, the identifiers, ``out``), then the run is
    written as one transaction (:meth:`RunDir.writer`): interrupted or failed, it leaves ``out`` as it was.

    Args:
        robot: the :class:`sysid.Robot` (the exact reference of every diagnostic).
        data: a dataset file; without it, the robot's default data are generated.
        models: identifier names (see :data:`sysid.identifiers.registry.IDENTIFIERS`).
        epochs: training epochs of the networks (their default if None); at least 1.
        seed: random seed of the data, the split and the training.
        out: the run directory; must be empty or absent unless ``overwrite``.
        test_kinds: kinds held out for testing (see :func:`default_split`).
        characters: character data file for the reacher's default data.
        overwrite: replace the run sysid wrote in ``out`` (only the files its manifest lists).
        progress: show progress bars.
        console: a rich Console for messages (or None).
        device: torch device of the networks.
        split: the held-out part (see :func:`default_split`); measured data default to ``auto``.
        drive_options: options of the drive model (:data:`sysid.identifiers.registry.DRIVE_OPTIONS`:
            friction, offsets, rotor inertia), passed to every identifier that models a drive; ``None`` values
            keep the data-dependent defaults (on for measured data).
        time_budget: wall-clock seconds of training per network (``None``: train every epoch); a network stops
            after the epoch that exceeds it. Without ``epochs`` the budget alone ends training (the epochs are
            then :data:`BUDGET_EPOCHS`, a bound never reached in practice).
        prior: the ``prior`` option of the identifiers that take one (``"urdf"``: DeLaN corrects the robot's own
            rigid-body model; the consistent linear fit is regularized toward its parameters, its default anyway);
            ``None``: each identifier's default.

    Returns:
        The :class:`IdentifyResult`.
    """
    from sysid.data import Dataset
    from sysid.experiments.defaults import default_dataset
    from sysid.identifiers.delan.model import PRIORS
    from sysid.identifiers.registry import IDENTIFIERS, make_identifier
    from sysid.report import build_report

    check_identify_options(data, epochs, time_budget, seed)
    if data is not None and characters is not None:
        raise DatasetError("--characters is the reacher's default data; with --data it is not read: drop one")
    if data is None:   # the default data's kinds are known before generating them (but the reacher's)
        from sysid.experiments.defaults import check_characters, default_kinds

        kinds = default_kinds(robot)
        missing = [k for k in test_kinds or [] if kinds is not None and k not in kinds]
        if missing:
            raise DatasetError(f"held-out kinds {missing} not in {robot.name}'s default data (kinds: {kinds})")
        check_characters(robot, characters)
    if models is not None and not models:
        raise ModelError("no identifier named (an empty models list, e.g. --models ''); name at least one, "
                         f"e.g. {','.join(DEFAULT_MODELS)} (`sysid identify --help` lists the defaults)")
    measured = data is not None and Dataset.read_meta(data).get("source") == "measured"
    if models is None and measured:
        models = list(MEASURED_MODELS)
    models = models or list(DEFAULT_MODELS)
    repeated = sorted({name for name in models if models.count(name) > 1})
    if repeated:
        raise ModelError(f"--models names {', '.join(repeated)} more than once; each identifier runs once per run")
    if "exact" in models and measured:
        raise ModelError("the exact model is the simulator's truth; measured data have none (the URDF's nominal "
                         "model is already the report's baseline row): leave 'exact' out of --models")
    trained = [name for name in models if name in IDENTIFIERS and "epochs" in (IDENTIFIERS[name].load().options or ())]
    unused = [flag for flag, value in (("--epochs", epochs), ("--time-budget", time_budget)) if value is not None]
    unused_note = (f"{' and '.join(unused)} set the networks' training; none of {', '.join(models)} is a network, "
                   "so it is not used") if unused and not trained else None
    if time_budget is not None and epochs is None:
        epochs = BUDGET_EPOCHS
    if prior not in PRIORS:
        raise ModelError(f"unknown prior {prior!r}; the one prior is 'urdf' (the robot's own rigid-body model)")
    takes_prior = [name for name in models
                   if name in IDENTIFIERS and "prior" in (IDENTIFIERS[name].load().options or ())]
    if prior is not None and not takes_prior:
        raise ModelError(f"a prior applies to delan, lr-consistent and grey; none of the models {', '.join(models)} "
                         "takes one")
    identifiers = [make_identifier(name, robot, epochs=epochs, seed=seed, device=device, time_budget=time_budget,
                                   **(drive_options or {}), **({"prior": prior} if name in takes_prior else {}))
                   for name in models]
    run = RunDir(out)
    say = console.print if console is not None else (lambda *a, **k: None)
    if unused_note:
        say(f"note: {unused_note}")
    with run.writer(overwrite=overwrite, protect=[data], models=models) as w:
        data_notes: list[str] = []
        if data is not None:
            dataset = Dataset.load(data, robot)   # another robot's joints are refused; another name only noted
            data_notes = [n for n in [dataset.robot_note(robot)] if n]
        else:
            say(f"generating the default data of {robot.name} ...")
            dataset = default_dataset(robot, seed=seed, characters=characters, progress=progress)
        train, test = default_split(dataset, test_kinds, seed, split)
        say(f"train: {train}\ntest:  {test}")
        if prior is not None and not dataset.measured:
            say("note: --prior urdf on generated data: the URDF is the model the data came from, so DeLaN's "
                "correction starts at the truth")
        w.save_dataset("train", train)
        w.save_dataset("test", test)
        fitted, timing = [], {}
        for name, ident in zip(models, identifiers):
            say(f"fitting {name} ...")
            t0 = time.perf_counter()
            model = ident.fit(train, progress=progress)
            timing[name] = time.perf_counter() - t0
            w.save_model(name, model)
            fitted.append(model)
        config = {"robot": robot.name, "urdf": str(robot.urdf_path), "models": models, "epochs": epochs,
                  "time_budget": time_budget, "prior": prior,
                  "seed": seed, "test_kinds": test.kinds, "train_kinds": train.kinds, "split": split,
                  "source": dataset.meta.get("source", "simulated"), "drive_options": drive_options or {},
                  "data_file": str(data) if data else None,
                  "dataset_meta": {k: v for k, v in dataset.meta.items() if k != "info"}, "fit_seconds": timing}
        w.save_config(config)
        say("running the diagnostics and writing the report ...")
        tables = run_diagnostics(fitted, test, robot, train=train)
        build_report(w.root, fitted, test, robot, tables, config, train=train)
    from sysid.diagnostics.measured import constant_notes, fit_notes, nominal_notes

    notes = (data_notes + nominal_notes(tables.get("nominal")) + fit_notes(tables.get("fit"))
             + constant_notes(tables.get("joint_rmse")))
    return IdentifyResult(run.root, tables["summary"], run.report_path, notes)


def report_from_run_dir(run_dir: str | Path, **options: Any) -> Path:
    """Rebuild the report of a finished run: load its models and data, run the diagnostics, write the report.

    The exact reference robot is the one saved with the first model (its URDF); the test data must match it.
    Models come in the order of the config's ``models``; the config's optional ``"diagnostics"`` mapping
    gives keyword arguments of :func:`sysid.diagnostics.run_all`, which ``options`` override. The run's
    manifest is brought up to date with the rewritten report and tables.

    Returns:
        The path of the written ``report.html``.

    Raises:
        SysidError: not a (complete) run directory, a malformed config; ModelError: no or unloadable models;
            DatasetError: missing, malformed or mismatched data.
    """
    from sysid.report import TABLES_DIR, build_report

    run = RunDir.open(run_dir)
    config = run.config()
    models = run.load_models()
    robot = models[0].robot
    test, train = run.load_data(robot)
    diag = config.get("diagnostics", {}) or {}
    if not isinstance(diag, dict):
        raise SysidError(f"{run.config_path}: 'diagnostics' must be a mapping of run_all options")
    opts = {**diag, **options}
    tables = run_diagnostics(models, test, robot, train=train, options=opts)
    with run.lock():
        ours = set(run.sysid_files())
        theirs = [f"{TABLES_DIR}/{name}.csv" for name in tables if f"{TABLES_DIR}/{name}.csv" not in ours
                  and (run.root / TABLES_DIR / f"{name}.csv").exists()]
        if theirs:  # a table this report adds, where a file of the user's lies: never replaced, never adopted
            raise SysidError(f"{run.root / theirs[0]} was not written by sysid and the report would replace it; "
                             "move it away first")
        stale = [rel for rel in ours if rel.startswith(f"{TABLES_DIR}/") and Path(rel).stem not in tables]
        path = build_report(run.root, models, test, robot, tables, config, train=train,
                            threshold=opts.get("threshold"))
        for rel in stale:
            (run.root / rel).unlink(missing_ok=True)
        written = [path.name] + [f"{TABLES_DIR}/{name}.csv" for name in tables]
        run.write_manifest([rel for rel in run.sysid_files() if rel not in stale] + written)
    return path
