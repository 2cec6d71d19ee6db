"""Bad option values of the ``sysid`` commands: one line each, exit 1, no traceback, before any work."""

from __future__ import annotations

import pytest
from test_cli import assert_clean_error, sysid_cli

import sysid
from sysid.data import generate_excitation

CASES = {
    "negative seed (generate)": (["generate", "ur5", "--count", "1", "--seed", "-1", "--out", "s.parquet"],
                                 ["seed", "-1"]),
    "negative seed (identify)": (["identify", "ur5", "--models", "lr", "--seed", "-1", "--out", "r"],
                                 ["--seed", "-1"]),
    "duration past memory": (["generate", "ur5", "--count", "1", "--duration", "1e9", "--out", "b.parquet"],
                             ["GiB", "memory available"]),
    "count past memory": (["generate", "ur5", "--count", "1000000000", "--out", "b.parquet"],
                          ["GiB", "lower the count"]),
    "zero rate": (["generate", "ur5", "--count", "1", "--rate", "0", "--out", "o.parquet"], ["rate", "0"]),
    "empty noise": (["generate", "ur5", "--count", "1", "--noise", "", "--out", "n.parquet"], ["--noise is empty"]),
    "characters for an arm (generate)": (["generate", "ur5", "--count", "1", "--characters", "bad.mat", "--out",
                                          "c.parquet"], ["reacher", "--characters"]),
    "characters for an arm (identify)": (["identify", "ur5", "--models", "lr", "--characters", "bad.mat", "--out",
                                          "r"], ["reacher", "--characters"]),
    "lock beyond limits": (["inspect", "panda", "--lock", "panda_finger_joint1=5"],
                           ["panda_finger_joint1", "outside its URDF limits"]),
    "lock beyond limits, revolute": (["inspect", "panda", "--lock", "panda_joint4=3"], ["panda_joint4", "-3.0718"]),
    "empty robot name": (["inspect", ""], ["no robot given"]),
    "unknown test kind": (["identify", "cartpole", "--models", "lr", "--test-kind", "nosuch", "--out", "r"],
                          ["nosuch", "swingup"]),
    "data is a folder": (["identify", "ur5", "--data", ".", "--models", "lr"], ["is a directory"]),
    "export to a non-URDF name": (["export", "no-such-model", "--urdf", "model.parquet"], ["ending in .urdf"]),
}


#: the cases that need the machine's free memory (``sysid.data._memory.available_memory``), unknown on some systems
MEMORY_CASES = ("duration past memory", "count past memory")


@pytest.mark.parametrize("case", list(CASES))
def test_bad_option_is_one_line_before_any_work(case, tmp_path):
    from sysid.data._memory import available_memory

    if case in MEMORY_CASES and available_memory() is None:
        pytest.skip("this system does not tell its free memory (/proc/meminfo, sysconf)")
    args, words = CASES[case]
    r = sysid_cli(*args, cwd=tmp_path)
    assert_clean_error(r, *words)
    assert "generating" not in r.stdout            # refused before the data are made
    assert list(tmp_path.iterdir()) == []          # nothing written


@pytest.mark.parametrize("args,words", [
    (["generate", "ur5", "--count", "abc", "--out", "g.parquet"], ["Invalid value for '--count'", "generate --help`)"]),
    (["generate", "ur5", "--count", "1.5", "--out", "g.parquet"], ["'--count'"]),
    (["identify", "ur5", "--bogus"], ["No such option: --bogus", "identify --help`)"]),
    (["identify"], ["Missing argument", "robot"]),
    (["idnetify", "ur5"], ["No such command 'idnetify'", "sysid.cli --help`)"]),
])
def test_a_command_line_that_does_not_parse_is_one_line_exit_2(args, words, tmp_path):
    """Typer's usage errors of a subcommand: one ``error:`` line naming the option and the help to read, exit 2."""
    r = sysid_cli(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.stderr, r.stderr
    assert all(w in lines[0] for w in words), lines[0]
    assert list(tmp_path.iterdir()) == []
    helped = sysid_cli("generate", "--help", cwd=tmp_path)
    assert helped.returncode == 0 and "Usage" in helped.stdout


def test_running_out_of_memory_is_one_line(monkeypatch, capsys):
    from sysid import cli

    def app():
        raise MemoryError("Unable to allocate 745. GiB for an array with shape (100000000000,) and data type float64")

    monkeypatch.setattr(cli, "app", app)
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 1
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: out of memory: Unable to allocate 745. GiB")


def test_library_refuses_what_cannot_fit_and_a_zero_rate(monkeypatch):
    from sysid.data import _memory

    monkeypatch.setattr(_memory, "available_memory", lambda: 8 * 2**30)
    robot = sysid.load_robot("ur5")
    with pytest.raises(sysid.SysidError, match="GiB"):
        generate_excitation(robot, count=1, duration=1e9)
    from sysid.experiments.defaults import default_dataset

    with pytest.raises(sysid.SysidError, match="rate must be a positive"):
        default_dataset(robot, count=1, rate=0.0)
    for seed in (-3, 2**64):   # numpy takes no negative seed, torch none of 2**64 or more
        with pytest.raises(sysid.SysidError, match="seed must be"):
            default_dataset(robot, count=1, seed=seed)
    from sysid.experiments.identify import check_identify_options
    from sysid.identifiers.training import TrainConfig

    with pytest.raises(sysid.SysidError, match=r"--seed must be a whole number from 0 to 2\*\*64 - 1"):
        check_identify_options(None, None, None, 2**64)
    for seed in (-1, 2**64):
        with pytest.raises(sysid.ModelError, match="seed must be an integer from 0 to"):
            TrainConfig(seed=seed)
    check_identify_options(None, None, None, 2**64 - 1)
    assert TrainConfig(seed=2**64 - 1).seed == 2**64 - 1


def test_a_run_without_its_config_says_so(tmp_path):
    """A run directory whose manifest is there but config.json is not: the message names config.json."""
    from sysid.experiments.run_dir import RunDir

    r = sysid_cli("identify", "ur5", "--models", "lr", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert_clean_error(sysid_cli("export", str(tmp_path / "run"), "--urdf", "m.urdf", cwd=tmp_path),
                       "looks like a run directory", "models")
    (tmp_path / "run" / "config.json").unlink()
    assert RunDir(tmp_path / "run").manifest() is not None
    assert_clean_error(sysid_cli("report", str(tmp_path / "run"), cwd=tmp_path), "config.json is missing")




def test_training_options_without_a_network_get_a_note(tmp_path):
    r = sysid_cli("identify", "ur5", "--models", "lr", "--epochs", "5", "--out", "run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "note: --epochs set the networks' training; none of lr is a network" in r.stdout


def test_inspect_evaluates_h_within_the_limits():
    """The Panda's neutral 0 is outside joint 4's limits: inspect moves it in and says so."""
    r = sysid_cli("inspect", "panda")
    assert r.returncode == 0, r.stderr
    assert "neutral with panda_joint4 at -0.0698 (moved into its URDF limits" in r.stdout
    assert "at q = neutral:" in sysid_cli("inspect", "ur5").stdout


def test_identify_help_names_the_data_sources_and_every_identifier():
    from sysid.identifiers.registry import IDENTIFIERS

    squeezed = "".join(sysid_cli("identify", "--help").stdout.split()).replace("│", "")   # the box wraps words
    assert "sysidimport" in squeezed and "replacingthedefaultlist" in squeezed
    assert all(name in squeezed for name in IDENTIFIERS)


def test_splitting_one_recording_points_to_its_tail():
    robot = sysid.load_robot("reacher")
    ds = generate_excitation(robot, count=1, duration=1.0, rate=50.0)
    with pytest.raises(sysid.SysidError, match=r"split_tail\(0.3\)"):
        ds.split()


def test_the_summary_keeps_model_names_whole_on_a_narrow_terminal(monkeypatch):
    import pandas as pd
    from rich.console import Console

    from sysid import cli

    narrow = Console(width=80, record=True, force_terminal=False)
    monkeypatch.setattr(cli, "console", narrow)
    summary = pd.DataFrame([{"rank": 1, "model": "delan-principled", "u_mse": 1.2e-3, "tau_mse": 1.1e-3,
                             "H_frob_rel": 0.05, "lambda_min": 0.01, "pd_violations": 0, "power_residual": 0.02,
                             "rollout_time_to_threshold": 1.5, "reference_rollout_time": 3.0}])
    cli._print_summary(summary, sysid.load_robot("cartpole"))
    assert "delan-principled" in narrow.export_text()


def test_the_memory_estimate_counts_one_trajectorys_regressor(monkeypatch):
    """1e7 samples of the UR5: 6.9 GiB of samples, but 87 GiB with the regressor of the condition number."""
    from sysid.data import _memory

    monkeypatch.setattr(_memory, "available_memory", lambda: 8 * 2**30)
    robot = sysid.load_robot("ur5")
    with pytest.raises(sysid.SysidError, match=r"1e\+07 samples\) would need about 8\d\.\d GiB, more than the 8 GiB"):
        generate_excitation(robot, count=1, duration=10.0, rate=1e6)
    monkeypatch.setattr(_memory, "available_memory", lambda: None)       # unknown: no check
    assert len(generate_excitation(robot, count=1, duration=0.5, rate=20.0)) == 10


def test_a_saved_urdfs_lock_is_not_checked_but_a_given_one_is_within_a_tolerance(tmp_path):
    """A model saved by an older sysid keeps a lock outside the limits in its robot.urdf: it still loads."""
    from sysid.robot.reduce import LIMIT_TOL, with_lock_elements

    panda = sysid.load_robot("panda")
    path = tmp_path / "locked.urdf"
    path.write_text(with_lock_elements(panda.urdf_text, {"panda_joint4": 0.0}))
    assert sysid.load_robot(path).nv == 6
    with pytest.raises(sysid.SysidError, match="outside its URDF limits"):
        sysid.load_robot("panda", lock={"panda_joint4": 0.0})
    hi = -0.0698                                   # joint 4's upper limit, rounded as inspect prints it
    assert sysid.load_robot("panda", lock={"panda_joint4": hi + 0.5 * LIMIT_TOL * 3.0}).nv == 6


def test_a_bad_rest_option_is_refused_before_the_logs_are_read(tmp_path):
    from sysid.data import SignalOptions

    with pytest.raises(sysid.SysidError, match="rest must be 'keep' or 'trim', got 'bogus'"):
        SignalOptions(rest="bogus")
    with pytest.raises(sysid.SysidError, match="decimate must be a positive integer, got 0"):
        SignalOptions(decimate=0)
    r = sysid_cli("import", "reacher", "missing-log.csv", "--rest", "bogus", "--out", "d.parquet", cwd=tmp_path)
    assert_clean_error(r, "rest must be")                 # not "missing-log.csv not found": the option first


def test_identify_refuses_a_dangling_symlink_as_its_run_directory(tmp_path):
    (tmp_path / "run").symlink_to(tmp_path / "nowhere")
    for extra in ([], ["--overwrite"]):
        r = sysid_cli("identify", "ur5", "--models", "lr", "--out", "run", *extra, cwd=tmp_path)
        assert_clean_error(r, "symlink to nothing")
        assert (tmp_path / "run").is_symlink() and not (tmp_path / "nowhere").exists()
