"""Tests of cli.py and `python reproduce.py`: options and where each job writes, every check
before any work, damaged data named with its remedy, short runs, the worker cap, and real
signals in every phase (import, runs, closing) on real processes, each bounded in time."""

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import cli
import experts
import figures
import reproduce as rp
import sweep

REPO = Path(__file__).resolve().parent
TINY_JOB = ["--settings", "pendulum-length", "--methods", "random", "--seeds", "1",
            "--episodes", "3", "--workers", "1"]


@pytest.fixture
def plots(monkeypatch):
    """Figures are test_figures.py's: here they are recorded, not drawn."""
    calls = []
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: calls.append(folder))
    return calls


@pytest.fixture
def no_experts(monkeypatch):
    """Fail the test if any expert is loaded or trained."""
    monkeypatch.setattr(rp, "ensure_experts", lambda *a, **k: pytest.fail("experts before checks"))
    monkeypatch.setattr(experts, "train_expert", lambda *a, **k: pytest.fail("expert trained"))


def usage_error(argv, capsys):
    with pytest.raises(SystemExit) as info:
        rp.main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err


# ---------------------------------------------------------------------------------------
# Options and where each job writes
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, name", [
    (["--seeds", "0"], "--seeds"),
    (["--episodes", "0"], "--episodes"),
    (["--workers", "0"], "--workers"),
    (["--final-window", "0"], "--final-window"),
    (["--episodes", "20", "--final-window", "21"], "final_window"),
    (["--seeds", "x"], "--seeds"),
    (["--settings", "pendulum"], "--settings"),
    (["--methods", "gail"], "--methods"),
    (["--quick", "--sensitivity"], "--sensitivity"),
    (["--sensitivity", "--animations"], "--animations"),
    (["--choices", "beta=3"], "--choices"),
    (["--settings"], "--settings"),
    (["--quick", "1"], "unrecognized arguments: 1"),       # a flag takes no value
])
def test_bad_option_values_are_usage_errors_naming_the_option(argv, name, capsys, no_experts, tmp_path):
    methods = [] if "--methods" in argv else ["--methods", "random"]
    err = usage_error(argv + methods + ["--results-dir", str(tmp_path)], capsys)
    assert name in err and "Traceback" not in err and err.startswith("usage: reproduce.py")


@pytest.mark.parametrize("argv", [["--seed", "3"], ["--setting", "pendulum-length"], ["--quic"]])
def test_the_command_line_takes_no_abbreviated_options(argv, capsys):
    assert "unrecognized arguments" in usage_error(argv, capsys)


def test_the_parser_defaults_are_the_documented_ones():
    args = cli.parser().parse_args([])
    assert vars(args) == {
        "quick": False, "sensitivity": False, "targets": False, "animations": False,
        "seeds": None, "episodes": None, "final_window": None,
        "settings": list(rp.SETTINGS), "methods": list(rp.RUN_KINDS),
        "choices": list(cli.studies.SENSITIVITY), "workers": os.cpu_count(),
        "results_dir": None, "figures_dir": None, "regenerate_experts": False,
        "experts_only": False}


def test_the_parser_reads_every_option_with_its_type():
    args = cli.parser().parse_args([
        "--sensitivity", "--seeds", "3", "--episodes", "50", "--final-window", "5",
        "--settings", "pendulum-mass", "cartpole-mass", "--methods", "scotil", "random",
        "--choices", "K=5", "beta=5", "--workers", "2", "--results-dir", "R",
        "--figures-dir", "F", "--regenerate-experts", "--experts-only"])
    assert (args.sensitivity, args.seeds, args.episodes, args.final_window) == (True, 3, 50, 5)
    assert args.settings == ["pendulum-mass", "cartpole-mass"]
    assert (args.methods, args.choices) == (["scotil", "random"], ["K=5", "beta=5"])
    assert (args.workers, args.results_dir, args.figures_dir) == (2, Path("R"), Path("F"))
    assert args.regenerate_experts and args.experts_only
    for flag in ("--quick", "--targets", "--animations"):
        assert getattr(cli.parser().parse_args([flag]), flag[2:])


def test_the_help_names_the_program_the_paper_and_each_default():
    p = cli.parser()
    text = p.format_help()
    assert p.prog == "reproduce.py" and "Figure 3" in p.description
    assert "arXiv:2307.10810" in p.description and "Ctrl-C" in p.description
    for said in (f"{cli.QUICK['seeds']} seeds, {cli.QUICK['episodes']} episodes",
                 f"default {cli.FULL['seeds']},", f"default {cli.FULL['episodes']})",
                 f"{cli.studies.SENSITIVITY_SEEDS} seeds per cell",
                 f"default {rp.ExperimentConfig.final_window},", "barycenter", "GIFs"):
        assert said in " ".join(text.split()), said


@pytest.fixture
def jobs(monkeypatch):
    """Every job and the expert loading recorded (name, args, kwargs), none of them run."""
    calls = []

    def record(name, answer):
        return lambda *args, **kwargs: calls.append((name, args, kwargs)) or answer
    for module, name in [(rp, "run_experiment"), (cli.studies, "run_sensitivity"),
                         (cli.studies, "run_targets"), (cli.studies, "make_animations")]:
        monkeypatch.setattr(module, name, record(name, {"result of": name}))
    monkeypatch.setattr(rp, "ensure_experts", record("ensure_experts", "EXPERT SETS"))
    for module, name in [(cli.stats, "format_verdict"), (cli.stats, "format_sensitivity"),
                         (cli.studies, "format_targets"), (cli.stats, "format_experts")]:
        monkeypatch.setattr(module, name, lambda result, name=name: f"{name} of {result}")
    return calls


def _config_of(call):
    config = call[2]["config"]
    return config.episodes, config.final_window, config.moving_window


@pytest.mark.parametrize("job, argv, runs, seeds", [
    ("run_experiment", ["--methods", "scotil", "random"], ["scotil", "random"], 2),
    ("run_sensitivity", ["--sensitivity", "--choices", "K=5"], ["K=5"], 2),
    ("run_targets", ["--targets"], None, 2),
])
def test_each_job_gets_exactly_what_its_options_say(job, argv, runs, seeds, jobs, tmp_path,
                                                    capsys):
    out, figs = tmp_path / "R", tmp_path / "F"
    argv = argv + ["--seeds", "2", "--episodes", "20", "--final-window", "5", "--settings",
                   "pendulum-mass", "--workers", "1", "--results-dir", str(out),
                   "--figures-dir", str(figs)]
    assert cli.run(argv) == 0
    (name, args, kwargs), = [c for c in jobs if c[0] != "ensure_experts"]
    assert name == job
    assert args == tuple(a for a in (["pendulum-mass"], runs, seeds) if a is not None)
    assert _config_of(jobs[-1]) == (20, 5, 10)
    assert {k: kwargs[k] for k in ("results_dir", "figures_dir", "expert_sets", "workers")} \
        == {"results_dir": out, "figures_dir": figs, "expert_sets": "EXPERT SETS", "workers": 1}
    assert jobs[0] == ("ensure_experts", (["pendulum-mass"],), {"regenerate": False, "workers": 1})
    printed = capsys.readouterr().out
    assert f"{job}" in printed and str(out) in printed and str(figs) in printed


def test_controls_alone_need_no_experts_and_short_runs_shrink_the_windows(jobs, tmp_path):
    assert cli.run(["--methods", "random", "constant", "--episodes", "7", "--seeds", "1",
                    "--results-dir", str(tmp_path)]) == 0
    (name, args, kwargs), = jobs
    assert name == "run_experiment" and kwargs["expert_sets"] is None
    assert args == (list(rp.SETTINGS), ["random", "constant"], 1) and _config_of(jobs[0]) == (7, 7, 7)


def test_quick_and_animations_take_their_presets(jobs, tmp_path):
    assert cli.run(["--quick", "--methods", "random", "--results-dir", str(tmp_path)]) == 0
    assert jobs[-1][1][2] == cli.QUICK["seeds"]
    assert _config_of(jobs[-1]) == (cli.QUICK["episodes"], 30, 10)
    assert cli.run(["--animations", "--results-dir", str(tmp_path), "--figures-dir",
                    str(tmp_path / "F")]) == 0
    assert jobs[-2] == ("ensure_experts", (list(cli.studies.ANIMATED),),
                        {"regenerate": False, "workers": os.cpu_count()})
    name, args, kwargs = jobs[-1]
    assert (name, args) == ("make_animations", (tmp_path / "F", list(cli.studies.ANIMATED)))
    assert kwargs["expert_sets"] == "EXPERT SETS" and _config_of(jobs[-1]) == (300, 30, 10)


def test_experts_only_regenerates_prints_their_table_and_runs_nothing(jobs, tmp_path, capsys):
    assert cli.run(["--experts-only", "--regenerate-experts", "--settings", "cartpole-mass",
                    "--results-dir", str(tmp_path)]) == 0
    assert jobs == [("ensure_experts", (["cartpole-mass"],),
                     {"regenerate": True, "workers": os.cpu_count()})]
    assert "format_experts of EXPERT SETS" in capsys.readouterr().out


def test_only_the_full_default_jobs_write_the_committed_figures():
    everything = (list(rp.SETTINGS), list(rp.RUN_KINDS))
    assert cli.paths("figure3", 10, 300, *everything) == (rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert cli.paths("targets", 10, 300, *everything) == (rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert cli.paths("quick", 3, 100, *everything) == (rp.RESULTS_DIR / "quick",) * 2
    import studies
    assert cli.paths("sensitivity", 6, 300, list(rp.SETTINGS), list(studies.SENSITIVITY)) == (
        rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert cli.paths("sensitivity", 2, 300, list(rp.SETTINGS),
                     list(studies.SENSITIVITY))[1] != rp.FIGURES_DIR
    assert cli.paths("animations", 1, 300, list(studies.ANIMATED), ["scotil"])[1] == rp.FIGURES_DIR
    small = cli.paths("figure3", 1, 30, ["pendulum-length"], ["random"])
    assert small[0] == small[1] and small[0].parent == rp.RESULTS_DIR
    assert small[0].name.startswith("custom-")
    assert small == cli.paths("figure3", 1, 30, ["pendulum-length"], ["random"])  # resumable
    assert small != cli.paths("figure3", 2, 30, ["pendulum-length"], ["random"])
    assert small == cli.paths("targets", 1, 30, ["pendulum-length"], ["random"])  # Figure 3's runs
    assert cli.paths("figure3", 9, 300, *everything)[1] != rp.FIGURES_DIR
    assert cli.paths("figure3", 1, 30, ["pendulum-length"], ["random"],
                     figures_dir="f")[1] == Path("f")
    assert cli.paths("figure3", 10, 300, *everything, results_dir="r") == (Path("r"), rp.FIGURES_DIR)


def test_a_small_run_leaves_the_committed_figures_alone(tmp_path, monkeypatch, capsys, plots):
    monkeypatch.setattr(rp, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(rp, "FIGURES_DIR", tmp_path / "figures")
    assert rp.main(TINY_JOB) == 0
    assert not (tmp_path / "figures").exists()
    (custom,) = (tmp_path / "results").iterdir()
    assert (custom / "summary.json").exists() and plots == [custom]
    out = capsys.readouterr().out
    assert str(custom / "summary.json") in out
    assert "pendulum-length   random" in out


def test_a_short_run_works_and_its_windows_follow_the_episode_count(tmp_path, plots, capsys):
    argv = TINY_JOB[:-4] + ["--episodes", "20", "--workers", "1", "--results-dir", str(tmp_path)]
    assert rp.main(argv) == 0
    config = json.loads((tmp_path / "summary.json").read_text())["config"]
    assert (config["episodes"], config["final_window"], config["moving_window"]) == (20, 20, 10)
    assert rp.main(TINY_JOB[:-4] + ["--episodes", "5", "--workers", "1", "--final-window", "2",
                                    "--results-dir", str(tmp_path)]) == 0
    config = json.loads((tmp_path / "summary.json").read_text())["config"]
    assert (config["episodes"], config["final_window"], config["moving_window"]) == (5, 2, 5)


def test_more_workers_than_runs_start_one_process_per_run(tmp_path, monkeypatch, plots):
    made = []
    real = sweep.pool
    monkeypatch.setattr(sweep, "pool", lambda workers=None: made.append(real(workers)) or made[-1])
    argv = ["--settings", "pendulum-length", "--methods", "random", "--seeds", "2",
            "--episodes", "3", "--workers", "1000", "--results-dir", str(tmp_path)]
    assert rp.main(argv) == 0
    assert [p._max_workers for p in made] == [2]


# ---------------------------------------------------------------------------------------
# Every check before any work
# ---------------------------------------------------------------------------------------
def test_a_results_dir_that_is_a_file_fails_before_any_expert_is_trained(tmp_path, capsys, no_experts):
    blocker = tmp_path / "file"
    blocker.write_text("")
    err = usage_error(["--regenerate-experts", "--settings", "pendulum-length",
                       "--results-dir", str(blocker)], capsys)
    assert "--results-dir" in err and str(blocker) in err


def test_a_busy_results_dir_is_refused_before_experts_are_trained(tmp_path, capsys, no_experts):
    fd = os.open(tmp_path / ".sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        os.write(fd, b"4242")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another sweep holds it
        code = rp.main(["--regenerate-experts", "--settings", "pendulum-length",
                        "--results-dir", str(tmp_path)])
    finally:
        os.close(fd)
    assert code == 1
    err = capsys.readouterr().err
    assert "process 4242" in err and str(tmp_path) in err


@pytest.mark.parametrize("damage", ["truncated", "empty", "nan"])
def test_a_damaged_demonstration_file_is_a_usage_error_naming_it_and_the_remedy(
        tmp_path, monkeypatch, capsys, damage):
    data = tmp_path / "data"
    shutil.copytree(REPO / "data", data)
    monkeypatch.setattr(experts, "expert_file",
                        lambda setting, data_dir=None: data / f"experts_{setting}.npz")
    monkeypatch.setattr(experts, "train_expert", lambda *a, **k: pytest.fail("expert trained"))
    path = data / "experts_pendulum-length.npz"
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:300])
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        with np.load(path) as f:
            arrays = {k: np.array(f[k]) for k in f.files}
        arrays["states_3"][5, 1] = np.nan
        np.savez(path, **arrays)
    err = usage_error(["--settings", "pendulum-length", "--methods", "scotil", "--seeds", "1",
                       "--episodes", "3", "--results-dir", str(tmp_path / "r")], capsys)
    assert str(path) in err and "--regenerate-experts" in err and "Traceback" not in err
    if damage == "nan":
        assert "not finite" in err
    assert not list((tmp_path / "r").glob("*.npz"))


# ---------------------------------------------------------------------------------------
# Real processes: a copy of the repository, so that edits elsewhere change nothing here
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    folder = tmp_path_factory.mktemp("repo")
    for path in REPO.glob("*.py"):
        shutil.copy(path, folder)
    shutil.copytree(REPO / "data", folder / "data")
    return folder


def command(copy, results, *options):
    return [sys.executable, "-u", str(copy / "reproduce.py"), *options, "--results-dir", str(results)]


def env_of(copy):
    return {**os.environ, "PYTHONPATH": str(copy), "MPLBACKEND": "Agg"}


@pytest.mark.slow
def test_a_damaged_demonstration_file_gives_one_message_and_no_traceback(copy, tmp_path):
    damaged = tmp_path / "repo"
    shutil.copytree(copy, damaged)
    path = damaged / "data" / "experts_cartpole-mass.npz"
    path.write_bytes(path.read_bytes()[:100])
    done = subprocess.run(command(damaged, tmp_path / "r", "--settings", "cartpole-mass",
                                  "--methods", "smmotil", "--seeds", "1", "--episodes", "3"),
                          env=env_of(damaged), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert str(path) in done.stderr and "--regenerate-experts" in done.stderr
    assert "Traceback" not in done.stderr


def group_members(pgid):
    """PIDs of live (non-zombie) processes in process group `pgid` (Linux /proc)."""
    members = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != b"Z" and int(fields[2]) == pgid:
            members.append(int(pid))
    return members


def wait_group_empty(pgid, seconds):
    deadline = time.monotonic() + seconds
    while group_members(pgid):
        if time.monotonic() > deadline:
            os.killpg(pgid, signal.SIGKILL)
            return False
        time.sleep(0.05)
    return True


def start(cmd, env, until):
    """Start `cmd` in its own session and read stdout until a line containing `until`."""
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    while until not in line:
        assert line, proc.stderr.read()
        line = proc.stdout.readline()
    return proc


def stopped(proc, seconds=20):
    """(return code, stderr) of a signalled process, killed if it outlives `seconds`."""
    try:
        _, err = proc.communicate(timeout=seconds)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return proc.returncode, err


def assert_one_line(code, err, signum):
    assert "Traceback" not in err, err
    assert code == 128 + signum, (code, err)
    assert err.count("\n") == 1 and err.startswith(f"interrupted ({signal.Signals(signum).name})"), err


LINUX = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                           reason="the signal tests read processes from Linux's /proc")
CLOSING_JOB = ["--settings", "pendulum-length", "--methods", "random", "--seeds",
               "2", "--episodes", "30", "--workers", "2"]


@pytest.fixture(scope="module")
def saved_sweep(copy, tmp_path_factory):
    """A finished tiny sweep: rerunning it spends all its time in the closing phase."""
    results = tmp_path_factory.mktemp("closing")
    done = subprocess.run(command(copy, results, *CLOSING_JOB), env=env_of(copy),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    summary = (results / "summary.json").read_bytes()
    return results, summary


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.15, 0.3])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_in_the_closing_phase_exits_with_one_line(copy, saved_sweep, signum, delay):
    results, summary = saved_sweep
    proc = start(command(copy, results, *CLOSING_JOB), env_of(copy), "already saved, 0 to compute")
    time.sleep(delay)  # the summary, summary.json, matplotlib's import, the figures
    proc.send_signal(signum)
    code, err = stopped(proc)
    assert_one_line(code, err, signum)
    assert "nothing was half-written" in err
    assert not list(results.glob("*.tmp"))
    json.loads((results / "summary.json").read_text())  # whole, old or new


def _numpy_loaded(pid):
    try:
        return "_multiarray_umath" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_command_imports_exits_with_one_line(copy, tmp_path, signum):
    proc = subprocess.Popen(command(copy, tmp_path, *TINY_JOB), env=env_of(copy),
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while not _numpy_loaded(proc.pid):  # reproduce.py is importing its modules
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.002)
    proc.send_signal(signum)
    code, err = stopped(proc)
    assert_one_line(code, err, signum)


def start_sweep(copy, results):
    """A real CLI sweep (2 workers, runs of ~10 s each) in its own session, once it computes."""
    proc = start(command(copy, results, "--settings", "pendulum-length", "--methods", "scotil",
                         "smmotil", "--seeds", "2", "--episodes", "300", "--workers", "2"),
                 env_of(copy), "to compute")
    deadline = time.monotonic() + 20
    while len(group_members(proc.pid)) < 3:  # the parent and its two workers
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.05)
    return proc


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("signum, to_group, twice", [
    (signal.SIGINT, True, False),    # Ctrl-C in a terminal: the whole foreground group
    (signal.SIGINT, True, True),     # Ctrl-C twice
    (signal.SIGTERM, False, False),  # kill PID: the parent only
    (signal.SIGTERM, True, False),   # kill -- -PGID: the whole group
    (signal.SIGTERM, True, True),
])
def test_a_signal_mid_run_stops_the_sweep_with_one_line_and_no_worker_left(
        copy, tmp_path, signum, to_group, twice):
    proc = start_sweep(copy, tmp_path)
    begin = time.monotonic()
    send = (lambda: os.killpg(proc.pid, signum)) if to_group else (lambda: proc.send_signal(signum))
    send()
    if twice:
        time.sleep(0.05)
        send()
    code, err = stopped(proc, 15)
    assert time.monotonic() - begin < 15
    assert "Traceback" not in err, err
    if twice:  # the second signal ends it at once: 128 + signum, or by the signal itself
        # when it lands in the interpreter's exit (a shell shows 128 + signum for both)
        assert code in (128 + signum, -signum), (code, err)
        assert err.count("\n") <= 1
    else:
        assert_one_line(code, err, signum)
        assert f"0 of 4 runs are saved in {tmp_path}; run the same command again to resume" in err
    assert wait_group_empty(proc.pid, 5), "a worker outlived the stopped sweep"
    assert not list(tmp_path.glob("*.tmp"))


@LINUX
@pytest.mark.slow
def test_workers_end_within_seconds_when_the_parent_is_killed(copy, tmp_path):
    proc = start_sweep(copy, tmp_path)
    proc.kill()  # SIGKILL: no handler runs in the parent
    proc.wait(timeout=5)
    assert wait_group_empty(proc.pid, 5), "a worker outlived its killed parent by > 5 s"
