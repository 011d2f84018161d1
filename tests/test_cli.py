"""The ``dije-gym`` command: every subcommand's help, one-line user errors with exit status 2,
nothing written before the arguments are checked, the missing-extra message, the reports."""

import argparse
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from dije_gym.baselines import cli
from dije_gym.baselines.bench.report import commit, machine, vector_extension, write_report
from dije_gym.baselines.cli import main, name_list

COMMANDS = [
    [],
    ["demo"],
    ["bench"],
    ["bench", "env"],
    ["bench", "flow"],
    ["bench", "estimator-speed"],
    ["bench", "estimator"],
    ["bench", "vacuum-resistance"],
    ["bench", "servo"],
    ["bench", "rl"],
    ["train"],
    ["eval"],
    ["curves"],
]
BENCH_TABLES = ["env", "flow", "estimator-speed", "estimator", "vacuum-resistance", "servo", "rl"]
EXTRA = 'pip install "dije_gym[rl]"'


@pytest.fixture(autouse=True)
def in_tmp_path(tmp_path, monkeypatch):
    """Relative default outputs (``outputs/``, ``runs/``) would land in the checkout."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(cli.TRACEBACK_VARIABLE, raising=False)


def one_error_line(capsys) -> str:
    """The one stderr line of a failed command (nothing on stdout, no traceback)."""
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("dije-gym") and ": error: " in err, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda argv: " ".join(argv) or "dije-gym")
def test_help_of_every_command_exits_0(argv, capsys):
    assert main([*argv, "--help"]) == 0
    assert capsys.readouterr().out.startswith(f"usage: {' '.join(['dije-gym', *argv])}")


def test_cli_help_lists_demo():
    """Moved from test_package.py: ``python -m dije_gym`` is the same command."""
    out = subprocess.run(
        [sys.executable, "-m", "dije_gym", "--help"], capture_output=True, text=True, check=True
    )
    assert "demo" in out.stdout and "bench" in out.stdout


def test_help_loads_neither_the_simulator_nor_the_rl_extra():
    """The CLI starts fast: the heavy modules load in the handlers, not to print help."""
    code = textwrap.dedent(
        f"""
        import contextlib, io, sys
        from dije_gym.baselines.cli import main
        with contextlib.redirect_stdout(io.StringIO()):
            codes = [main([*argv, "--help"]) for argv in {COMMANDS!r}]
        assert codes == [0] * len(codes), codes
        heavy = ("mujoco", "numba", "torch", "stable_baselines3", "matplotlib", "dije_gym.envs")
        print(sorted(m for m in sys.modules if any(m == h or m.startswith(h + ".") for h in heavy)))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--task", "nosuch"], "argument --task: invalid choice: 'nosuch'"),
        (["bench", "servo", "--controllers", "dije,pid"], "unknown controller 'pid'; valid: dije, oracle"),
        (["bench", "servo", "--tasks", "reach,nosuch"], "unknown task 'nosuch'; valid: reach, rake, vacuum"),
        (["bench", "estimator", "--distractors", "walk,dance"], "unknown distractor 'dance'"),
        (["bench", "estimator", "--flows", "dis,lk"], "unknown flow 'lk'"),
        (["bench", "rl", "--runs", "reach/a2c/dije/100"], "unknown algo 'a2c'"),
        (["bench", "rl", "--distractor", "dance"], "invalid choice: 'dance'"),
        (["bench", "estimator-speed", "--transport", "teleport"], "invalid choice: 'teleport'"),
        (
            ["bench", "flow", "--variants", "dis_lean;lk"],
            "unknown flow variants ['lk']; valid (';'-separated for --variants): dis_lean; ",
        ),
        (["bench", "flow", "--scale", "7"], "scale must divide the 320x240 image"),
        (["eval", "--scripted", "pid"], "invalid choice: 'pid'"),
        (["eval", "missing.zip"], "no model file missing.zip"),
        (["eval"], "give either MODEL or --scripted CONTROLLER"),
        (["curves", "nosuch"], "no run folder nosuch"),
        (["curves", "run", "--reference", "DIJE servo"], "must be NAME=RATE"),
        (["train", "--hyperparams", "{oops"], "argument --hyperparams: not valid JSON"),
        (["bench", "estimator", "--measure-from", "30"], "--measure-from 30 must be in [0, --seconds 20)"),
        (["bench", "estimator", "--motion-kwargs", '{"ou": {}}', "--motions", "sines"], "not in --motions"),
        (["bench", "estimator", "--motion-kwargs", '{"ou": 3}', "--motions", "ou"], "must be JSON objects"),
        (["bench", "estimator", "--dis-settings", '{"Stride": 6}'], "--dis-settings: unknown DIS setting"),
        (["bench", "estimator", "--dis-settings", '{"PatchStride": 6}', "--flows", "gt"], "needs a DIS flow"),
        (["bench", "servo", "--servo-kwargs", '{"w": 1}'], "['w'] are not arguments of the dije servo"),
        (
            ["bench", "servo", "--wrapper-kwargs", '{"bogus": 1}'],
            "--wrapper-kwargs ['bogus'] are not DIJEWrapper",
        ),
        (["bench", "servo", "--wrapper-kwargs", '{"flow": "dis"}'], "(give the flow with --flow)"),
        (
            ["bench", "estimator", "--still-seconds", "0.5"],
            "--still-seconds 0.5 must be 0 (no stillness) or at least 1",
        ),
        (["bench", "flow", "--frames", "5"], "--frames must exceed the 5 settling frames"),
        (["bench", "env", "--doc", "."], "argument --doc: . is a folder"),
        (["bench"], "required: BENCHMARK"),
    ],
)
def test_user_errors_are_one_line_exit_2_and_write_nothing(argv, message, tmp_path, capsys):
    assert main(argv) == 2
    err = one_error_line(capsys)
    assert message in err
    assert list(tmp_path.iterdir()) == []


def test_eval_of_a_missing_model_names_the_model_not_its_config(capsys):
    assert main(["eval", "runs/missing.zip"]) == 2
    err = one_error_line(capsys)
    assert err == "dije-gym: error: no model file runs/missing.zip (dije-gym train writes RUN/model.zip)\n"
    assert "config.json" not in err


def test_eval_of_a_model_without_its_config_names_the_config(tmp_path, capsys):
    (tmp_path / "model.zip").write_bytes(b"")
    assert main(["eval", "model.zip"]) == 2
    assert "no config.json beside model.zip" in one_error_line(capsys)


def test_estimator_bench_rejects_unknown_names(capsys):
    """Moved from test_benchmarks.py (the CLI half): argparse's error, now a returned 2."""
    for flag, value in (("--motions", "nosuch"), ("--configs", "nosuch"), ("--motions", "nosuch.module:f")):
        assert main(["bench", "estimator", flag, value]) == 2
        assert "nosuch" in one_error_line(capsys)


def test_cli_rejects_a_non_positive_count(capsys):
    """Moved from test_benchmarks.py."""
    assert main(["bench", "env", "--steps", "0"]) == 2
    assert "positive integer" in one_error_line(capsys)


@pytest.mark.parametrize(
    "args, needs_sb3",
    [
        (["--task", "nosuch"], False),
        (["--obs", "rgb"], False),
        (["--steps", "-5"], False),
        (["--hyperparams", '{"nope": 1}'], True),
        (["--algo", "ppo", "--hyperparams", '{"noise_std": 0.1}'], True),
        (["--task-kwargs", '{"nope": 1}'], True),
        (["--task-kwargs", '{"success_px": -3}'], True),
        (["--task-kwargs", '{"distractor": "none"}'], True),
    ],
)
def test_train_with_a_bad_argument_creates_no_run_folder(args, needs_sb3, tmp_path, capsys):
    if needs_sb3:
        pytest.importorskip("stable_baselines3")
    out = tmp_path / "x"
    assert main(["train", "--out", str(out), "--steps", "10", *args]) == 2
    one_error_line(capsys)
    assert not out.exists()


def test_curves_of_a_run_without_a_learning_curve_writes_nothing(tmp_path, capsys):
    (tmp_path / "run" / "monitor").mkdir(parents=True)
    png = tmp_path / "plots" / "curves.png"
    assert main(["curves", "run", "--out", str(png)]) == 2
    assert "the run run has no learning curve" in one_error_line(capsys)
    assert not (tmp_path / "plots").exists()


def test_an_output_path_under_a_file_is_rejected_before_anything_runs(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    for argv in (["demo", "--out", "file/videos"], ["curves", "run", "--out", "file/c.png"]):
        assert main(argv) == 2
        assert "file is a file, not a folder" in one_error_line(capsys)


@pytest.mark.parametrize(
    "argv, missing",
    [
        (["train", "--out", "x"], "stable_baselines3"),
        # SB3 imports without tensorboard and needs it only in learn(), after the run folder exists
        (["train", "--out", "x"], "tensorboard"),
        (["bench", "rl", "--out", "x"], "stable_baselines3"),
    ],
)
def test_a_missing_rl_extra_is_one_line(argv, missing, monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, missing, None)  # what `import` does when it is absent
    tiny = ["--steps", "16", "--episode-frames", "8", "--eval-every", "16"] if argv[0] == "train" else []
    assert main([*argv, *tiny]) == 2
    command = "train" if argv[0] == "train" else "bench rl"
    assert one_error_line(capsys) == f"dije-gym: error: {command} needs the RL extra: {EXTRA}\n"
    assert not (tmp_path / "x").exists()


def test_only_the_rl_modules_count_as_the_missing_extra():
    assert cli._needs_rl_extra(ModuleNotFoundError("x", name="torch.nn"))
    # SB3's own message where tensorboard is missing has no module name
    assert cli._needs_rl_extra(
        ImportError("Trying to log data to tensorboard but tensorboard is not installed.")
    )
    assert not cli._needs_rl_extra(ModuleNotFoundError("x", name="numpy"))


def test_a_bug_keeps_its_traceback_and_a_value_error_is_one_line(monkeypatch, tmp_path, capsys):
    import dije_gym.baselines.rl.train as train_module

    (tmp_path / "run").mkdir()

    def broken(run):
        raise RuntimeError("a bug")

    monkeypatch.setattr(train_module, "eval_curve", broken)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["curves", "run"])
    monkeypatch.setattr(train_module, "eval_curve", lambda run: (_ for _ in ()).throw(ValueError("bad\nrun")))
    assert main(["curves", "run"]) == 2
    assert one_error_line(capsys) == "dije-gym: error: bad run\n"
    monkeypatch.setenv(cli.TRACEBACK_VARIABLE, "1")
    with pytest.raises(ValueError, match="bad"):
        main(["curves", "run"])
    assert not (tmp_path / "outputs").exists()


def test_name_list_accepts_valid_and_rejects_invalid_items():
    tasks = name_list(("reach", "rake", "vacuum"), "task")
    assert tasks("reach,rake") == ("reach", "rake")
    assert tasks(" vacuum ") == ("vacuum",)
    with pytest.raises(argparse.ArgumentTypeError, match="unknown task 'nosuch'; valid: reach, rake, vacuum"):
        tasks("reach,nosuch")
    for bad in ("", "reach,,rake", "reach,reach"):
        with pytest.raises(argparse.ArgumentTypeError):
            tasks(bad)


def test_the_literal_name_tuples_equal_the_real_ones():
    import dije_gym.estimator
    from dije_gym.envs.distractor import DISTRACTOR_MODES

    assert cli.DISTRACTORS == DISTRACTOR_MODES
    assert cli.TRANSPORTS == dije_gym.estimator.TRANSPORTS


def test_every_name_argument_has_its_choices():
    parser = cli.build_parser()
    sub = parser._subparsers._group_actions[0].choices
    bench = sub["bench"]._subparsers._group_actions[0].choices
    for command, parsers in (("", sub), ("bench ", bench)):
        for name, p in parsers.items():
            for action in p._actions:
                if set(action.option_strings) & {"--task", "--algo", "--obs", "--distractor", "--scripted"}:
                    assert action.choices, f"{command}{name} {action.option_strings}"
    assert set(BENCH_TABLES) <= set(bench)
    for name in BENCH_TABLES:  # every benchmark that prints a table can write it as a report
        assert any("--doc" in a.option_strings for a in bench[name]._actions), name


def test_write_report_stamps_the_command(tmp_path):
    path = tmp_path / "docs" / "report.md"
    write_report(path, "Env steps per second", "| a |\n|---|\n", ["bench", "env", "--doc", "my doc.md"])
    text = path.read_text()
    assert text.startswith("# Env steps per second\n\nGenerated by `dije-gym bench env --doc 'my doc.md'`")
    assert f"on commit {commit()}; machine: {machine()}." in text and "cores" in machine()
    assert text.endswith(".\n\n| a |\n|---|\n")


def test_the_machine_names_the_widest_vector_extension():
    assert vector_extension("fpu sse4_2 avx avx2 avx512f avx512bw") == "AVX-512"
    assert vector_extension("fpu sse4_2 avx avx2 fma") == "AVX2"
    assert vector_extension("fpu sse4_1 sse4_2") == "SSE4.2"
    assert vector_extension("fp asimd") == ""  # not x86: no extension named
    assert vector_extension("") == ""


def test_bench_vacuum_resistance_doc(monkeypatch, tmp_path, capsys):
    import dije_gym.baselines.bench.vacuum as vacuum

    measured = {"forward_speed": 0.5, "forward_resistance": 4.0, "sideways_speed": 0.01}
    measured |= {"sideways_resistance": 200.0, "ratio": 50.0}
    monkeypatch.setattr(vacuum, "measure_resistance", lambda force: measured)
    assert main(["bench", "vacuum-resistance", "--doc", "docs/vacuum.md"]) == 0
    text = Path("docs/vacuum.md").read_text()
    assert text.startswith(
        "# Vacuum cleaner resistance\n\nGenerated by `dije-gym bench vacuum-resistance --doc"
    )
    assert "Setup: push 2 N for 1 s" in text and "| sideways | 0.0100 | 200.0 |" in text
    assert "ratio sideways / forward: 50" in capsys.readouterr().out


def test_bench_env_doc(monkeypatch, tmp_path):
    import dije_gym.baselines.bench.env as env

    stages = {"flow (DIS, still test)": (3.0, 3.2), "estimator step": (1.0, 1.1)}
    rows = [
        {"env": "Reacher-v5", "steps_per_s": 100.0, "ratio": 1.0},
        {"env": "rl", "steps_per_s": 50.0, "ratio": 0.5, "to_bare": 0.5, "dije_ms": 4.0, "dije_mean_ms": 4.3}
        | {"stages": stages},
    ]
    monkeypatch.setattr(env, "bench_env", lambda *args, **kwargs: rows)
    assert main(["bench", "env", "--doc", "env.md"]) == 0
    text = Path("env.md").read_text()
    assert text.startswith("# Env steps per second\n\n") and "Setup: pinned to one core; Python" in text
    assert env.format_rows(rows) in text
    assert (
        "DIJE's own cost a step by stage, rl:" in text
        and "| flow (DIS, still test) | 3.00 | 3.20 | 75% |" in text
    )
    assert env.format_stages(rows[:1]) == ""


def test_train_and_eval_commands(tmp_path, capsys):
    """Moved from test_rl.py: a tiny TD3 run through the commands, then eval and curves (the run
    now has a learning curve: curves refuses one without)."""
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        code = main(
            [
                "train",
                "--algo",
                "td3",
                "--obs",
                "privileged",
                "--steps",
                "64",
                "--out",
                str(tmp_path),
                "--hyperparams",
                '{"learning_starts": 32, "batch_size": 16, "buffer_size": 200}',
                # short episodes and evaluations: a learning curve for curves to plot
                "--episode-frames",
                "16",
                "--eval-every",
                "32",
                "--eval-episodes",
                "1",
            ]
        )
        assert code == 0
        model = tmp_path / "reach_td3_privileged_s0" / "model.zip"
        assert model.is_file()
        assert main(["eval", str(model), "--episodes", "1", "--frames", "10"]) == 0
        assert "| reach | td3 on privileged (seed 0) | 64 |" in capsys.readouterr().out
        assert (
            main(["eval", "--scripted", "oracle", "--task", "reach", "--episodes", "1", "--frames", "10"])
            == 0
        )
        assert "| reach | scripted oracle servo | 0 |" in capsys.readouterr().out
        png = tmp_path / "curves.png"
        argv = ["curves", str(model.parent), "--out", str(png), "--reference", "DIJE servo=0.9"]
        assert main(argv) == 0
        assert png.stat().st_size > 1000
    finally:
        torch.set_num_threads(threads)
