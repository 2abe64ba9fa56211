"""Tests of reproduce.py: each option reaches its job, where each job writes, the checks before
any work, and real processes (reruns redo only what changed, modules load once, signals)."""

import contextlib
import dataclasses
import fcntl
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import reproduce
from experiment import experts, figure3, figures, prepare, runs, stats, studies, sweep


REPO = Path(__file__).resolve().parent.parent
TINY_JOB = ["--settings", "pendulum-length", "--methods", "random", "--seeds", "1",
            "--episodes", "3", "--workers", "1"]


@pytest.fixture
def no_experts(monkeypatch):
    """Fail the test if any expert is loaded or trained."""
    monkeypatch.setattr(experts, "ensure_experts", lambda *a, **k: pytest.fail("experts before checks"))
    monkeypatch.setattr(experts, "train_expert", lambda *a, **k: pytest.fail("expert trained"))


def usage_error(argv, capsys):
    """The stderr of `reproduce.main(argv)`, which must exit with status 2 (a usage error)."""
    with pytest.raises(SystemExit) as info:
        reproduce.main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.startswith("usage: reproduce.py") and "Traceback" not in err
    return err


# --- Each option reaches its job, and each job writes where it should ----------------------
@pytest.mark.parametrize("argv, named", [
    (["--seeds", "0"], r"--seeds\b.*\b0\b"), (["--episodes", "0"], r"--episodes\b.*\b0\b"),
    (["--workers", "0"], r"--workers\b.*\b0\b"), (["--final-window", "0"], r"--final-window\b.*\b0\b"),
    (["--episodes", "20", "--final-window", "21"], r"final.window\b.*\b21\b"),
    (["--seeds", "x"], r"--seeds\b.*'x'"), (["--settings", "pendulum"], r"--settings\b.*'pendulum'"),
    (["--methods", "gail"], r"--methods\b.*'gail'"), (["--choices", "beta=3"], r"--choices\b.*'beta=3'"),
    (["--quick", "--sensitivity"], r"--sensitivity\b.*--quick\b"),
    (["--sensitivity", "--animations"], r"--animations\b.*--sensitivity\b"),
    (["--settings"], r"--settings\b"), (["--quick", "1"], r"unrecognized arguments: 1"),
    (["--regenerate-experts", "--results-dir", "/dev/null/r"], r"--results-dir /dev/null/r\b"),
    (["--seed", "3"], r"unrecognized arguments: --seed 3"),  # no abbreviated options
    (["--quic"], r"unrecognized arguments: --quic"), (["--setting", "x"], r"arguments: --setting x"),
    (["--results-dir", ""], r"--results-dir: must name a folder, got ''"),  # not the working dir
    (["--figures-dir", ""], r"--figures-dir: must name a folder, got ''"),
    (["--seeds", "1", "--seeds", "2"], r"--seeds is given 2 times"),
    (["--seeds=1", "--seeds", "2"], r"--seeds is given 2 times"),  # the --option=value form
    (["--regime", "--episodes=5", "--episodes=6"], r"--episodes is given 2 times"),
    (["--regime", "--settings=pendulum-mass", "--settings", "cartpole-mass"], r"--settings is given 2"),
    (["--settings", "pendulum-mass", "--settings", "pendulum-mass"], r"--settings is given 2"),
    (["--settings", "pendulum-mass", "pendulum-mass"], r"--settings\b.*'pendulum-mass', 'pend"),
    (["--sensitivity", "--choices", "K=5", "K=5"], r"--choices\b.*'K=5', 'K=5'"),
    (["--methods", "random", "random"], r"--methods\b.*'random', 'random'"),
    (["--seeds", "1000000000000000000"], r"--seeds and --episodes: 24,0.* runs of 300 .*GiB"),
    (["--episodes", "1000000000000"], r"--seeds and --episodes: 240 runs of 1,000,000,000,000"),
    (["--seeds", "1000000"], r"--seeds and --episodes: 24,000,000 runs .* memory"),
    (["--sensitivity", "--seeds", "10000000"], r"--seeds and --episodes: 720,000,000 runs"),
    (["--regime", "--seeds", "10000000"], r"--seeds and --episodes: 340,000,000 runs"),
    (["--animations", "--episodes", "10000000000"], r"error: --episodes: .* lower --episodes\n"),
    (["--settings", "pendulum-length", "--methods", "random", "--seeds", "10000000"],  # each term
     r"10,000,000 runs of 300 .* and the summary's bootstrap .* GiB of memory \([\d.,]+ \+ [\d.,]+ GiB\)"),
])
def test_a_bad_option_is_a_usage_error_naming_the_option_and_the_value_before_any_file(
        argv, named, capsys, no_experts, tmp_path, monkeypatch):
    monkeypatch.setattr(prepare, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(prepare, "FIGURES_DIR", tmp_path / "figures")
    assert re.search(named, usage_error(argv, capsys))
    assert not list(tmp_path.iterdir())  # no folder made, no lock taken


@pytest.mark.parametrize("argv, option, job", [  # every option a job does not read
    (["--choices", "K=5"], "--choices", "the Figure 3 reproduction"),
    (["--quick", "--choices", "K=5"], "--choices", "--quick"),
    (["--sensitivity", "--methods", "scotil"], "--methods", "--sensitivity"),
    (["--targets", "--methods", "scotil"], "--methods", "--targets"),
    (["--targets", "--choices", "K=5"], "--choices", "--targets"),
    (["--regime", "--methods", "scotil"], "--methods", "--regime"),
    (["--regime", "--choices", "K=5"], "--choices", "--regime"),
    (["--regime", "--choices=K=5"], "--choices", "--regime"),  # the --option=value form
    (["--animations", "--seeds=2"], "--seeds", "--animations"),
    (["--sensitivity", "--methods=scotil"], "--methods", "--sensitivity"),
    (["--experts-only", "--episodes=5"], "--episodes", "--experts-only"),
    *[(["--animations", option, value], option, "--animations") for option, value in [
        ("--seeds", "2"), ("--final-window", "5"), ("--methods", "scotil"),
        ("--choices", "K=5"), ("--results-dir", "r")]],
    *[(["--experts-only", option, *value], option, "--experts-only") for option, value in [
        ("--seeds", ["2"]), ("--episodes", ["5"]), ("--final-window", ["5"]),
        ("--methods", ["scotil"]), ("--choices", ["K=5"]), ("--figures-dir", ["f"]),
        ("--quick", []), ("--sensitivity", []), ("--targets", []), ("--regime", []),
        ("--animations", [])]],
])
def test_an_option_the_job_does_not_read_is_refused_naming_the_option_and_the_job(
        argv, option, job, capsys, no_experts, tmp_path, monkeypatch):
    monkeypatch.setattr(prepare, "RESULTS_DIR", tmp_path)
    err = usage_error(argv, capsys)
    assert f"{option} is not read by {job}" in err and not list(tmp_path.iterdir()), err


@pytest.fixture
def jobs(monkeypatch):
    """Every job and the expert loading recorded as (name, args, kwargs), none of them run."""
    calls = []
    for module, name in [(figure3, "run_experiment"), (studies, "run_sensitivity"),
                         (studies, "run_targets"), (studies, "make_animations"),
                         (experts, "ensure_experts")]:
        monkeypatch.setattr(module, name, lambda *a, name=name, **k: calls.append((name, a, k))
                            or ("EXPERT SETS" if name == "ensure_experts" else {"of": name}))
    for module, name in [(stats, "format_verdict"), (stats, "format_sensitivity"),
                         (studies, "format_targets"), (stats, "format_experts")]:
        monkeypatch.setattr(module, name, lambda result, name=name: f"{name} of {result}")
    return calls


EVERY = list(experts.SETTINGS)
SMALL = ["--seeds", "2", "--episodes", "20", "--final-window", "5", "--settings", "pendulum-mass",
         "--workers", "1"]
JOBS = [  # argv, the job and its positional arguments, its config's (episodes, final_window,
    # moving_window), ensure_experts' (settings, regenerate) or None when it is not called
    ([], "run_experiment", (EVERY, list(runs.RUN_KINDS), 10), (300, 30, 10), (EVERY, False)),
    (["--methods", "scotil", "random", *SMALL], "run_experiment",
     (["pendulum-mass"], ["scotil", "random"], 2), (20, 5, 10), (["pendulum-mass"], False)),
    (["--methods", "random", "constant", "--episodes", "7", "--seeds", "1"], "run_experiment",
     (EVERY, ["random", "constant"], 1), (7, 7, 7), None),  # controls alone read no experts
    (["--regenerate-experts", "--methods", "random"], "run_experiment",
     (EVERY, ["random"], 10), (300, 30, 10), (EVERY, True)),
    (["--quick"], "run_experiment", (EVERY, list(runs.RUN_KINDS), 3), (100, 30, 10), (EVERY, False)),
    (["--sensitivity"], "run_sensitivity", (EVERY, list(studies.SENSITIVITY), studies.SENSITIVITY_SEEDS),
     (300, 30, 10), (EVERY, False)),
    (["--sensitivity", "--choices", "K=5", *SMALL], "run_sensitivity", (["pendulum-mass"], ["K=5"], 2),
     (20, 5, 10), (["pendulum-mass"], False)),
    (["--targets", *SMALL], "run_targets", (["pendulum-mass"], 2), (20, 5, 10), (["pendulum-mass"], False)),
    (["--animations"], "make_animations", (list(studies.ANIMATED),), (300, 30, 10),
     (list(studies.ANIMATED), False)),
    (["--experts-only", "--regenerate-experts", "--settings", "cartpole-mass", "--workers", "2"],
     None, None, None, (["cartpole-mass"], True)),
]
TABLES = {"run_experiment": "format_verdict", "run_sensitivity": "format_sensitivity",
          "run_targets": "format_targets", None: "format_experts"}


@pytest.mark.parametrize("argv, job, args, windows, loaded", JOBS)
def test_each_job_receives_what_its_options_say(argv, job, args, windows, loaded, jobs, tmp_path,
                                                capsys):
    out, figs = tmp_path / "R", tmp_path / "F"
    folders = {"--results-dir": str(out), "--figures-dir": str(figs)}
    job_flag = "--experts-only" if job is None else "--animations" if job == "make_animations" else None
    folders.pop({"--experts-only": "--figures-dir", "--animations": "--results-dir"}.get(job_flag, ""), None)
    assert reproduce.run(argv + [x for item in folders.items() for x in item]) == 0
    workers = int(argv[argv.index("--workers") + 1]) if "--workers" in argv else os.cpu_count()
    assert [name for name, _, _ in jobs] == ["ensure_experts"] * bool(loaded) + [job] * bool(job)
    if loaded:
        assert jobs[0][1:] == ((loaded[0],), {"regenerate": loaded[1], "workers": workers})
    printed = capsys.readouterr().out
    if job in TABLES:  # the table of what the job returned
        assert f"{TABLES[job]} of {'EXPERT SETS' if job is None else {'of': job}}" in printed
    if job is None:
        return
    name, got, kwargs = jobs[-1]
    if job != "make_animations":  # a study's one prepare.Sweep: its seeds after the others
        *got, plan = got
        kwargs = {f.name: getattr(plan, f.name) for f in dataclasses.fields(plan)}
        got = (*got, kwargs["seeds"])
    assert kwargs["config"] == dataclasses.replace(runs.ExperimentConfig(), **dict(zip(
        ("episodes", "final_window", "moving_window"), windows)))
    assert kwargs["expert_sets"] == ("EXPERT SETS" if loaded else None) and str(figs) in printed
    if job == "make_animations":
        assert got == (figs, *args)
    else:
        assert got == args and (kwargs["results_dir"], kwargs["figures_dir"], kwargs["workers"]) == (
            out, figs, workers)


def test_only_the_full_default_jobs_write_the_committed_figures():
    results, figs, paths = prepare.RESULTS_DIR, prepare.FIGURES_DIR, reproduce.paths
    everything, cells = (EVERY, list(runs.RUN_KINDS)), (EVERY, list(studies.SENSITIVITY))
    assert paths("figure3", 10, 300, *everything) == paths("targets", 10, 300, *everything) == (
        results / "full", figs) == paths("sensitivity", 6, 300, *cells)
    assert paths("quick", 3, 100, *everything) == (results / "quick",) * 2
    assert paths("quick", 1, 2, ["pendulum-length"], ["random"]) == paths(  # not quick's folder
        "figure3", 1, 2, ["pendulum-length"], ["random"]) != (results / "quick",) * 2
    assert paths("quick", 3, 100, *everything, window=7)[0].name.startswith("custom-")
    assert paths("figure3", 10, 300, *everything, window=5)[1] != figs  # its own summary
    assert paths("figure3", 10, 300, *everything, window=30)[1] == figs  # the default window
    assert paths("animations", 1, 300, list(studies.ANIMATED), ["scotil"])[1] == figs
    assert paths("sensitivity", 2, 300, *cells)[1] != figs != paths("figure3", 9, 300, *everything)[1]
    small = paths("figure3", 1, 30, ["pendulum-length"], ["random"])
    assert small[0] == small[1] and small[0].parent == results and small[0].name.startswith("custom-")
    assert small == paths("figure3", 1, 30, ["pendulum-length"], ["random"])  # resumable
    assert small == paths("targets", 1, 30, ["pendulum-length"], ["random"])  # Figure 3's runs
    assert small != paths("figure3", 2, 30, ["pendulum-length"], ["random"])
    assert paths("figure3", 1, 30, ["pendulum-length"], ["random"], figures_dir="f")[1] == Path("f")
    assert paths("figure3", 10, 300, *everything, results_dir="r") == (Path("r"), figs)


def test_a_small_run_writes_its_own_folder_and_leaves_the_committed_figures_alone(
        tmp_path, monkeypatch, capsys):
    plots = []
    monkeypatch.setattr(figures, "plot_figure3", lambda summary, folder: plots.append(folder))
    monkeypatch.setattr(prepare, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(prepare, "FIGURES_DIR", tmp_path / "figures")
    assert reproduce.main(TINY_JOB) == 0
    (custom,) = (tmp_path / "results").iterdir()
    assert not (tmp_path / "figures").exists() and plots == [custom]
    assert str(custom / "summary.json") in capsys.readouterr().out
    config = json.loads((custom / "summary.json").read_text())["config"]
    assert (config["episodes"], config["final_window"], config["moving_window"]) == (3, 3, 3)


# --- Every check before any work -------------------------------------------------------------
@pytest.mark.parametrize("busy", ["results", "figures"])  # two sweeps, one figures dir
def test_a_busy_results_or_figures_dir_is_refused_naming_its_holder_before_experts_are_trained(
        tmp_path, capsys, no_experts, busy):
    (tmp_path / busy).mkdir()
    fd = os.open(tmp_path / busy / ".sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        os.write(fd, b"4242")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another sweep holds it
        code = reproduce.main(["--regenerate-experts", "--settings", "pendulum-length",
                               "--results-dir", str(tmp_path / "results"),
                               "--figures-dir", str(tmp_path / "figures")])
    finally:
        os.close(fd)
    err = capsys.readouterr().err
    assert code == 1 and f"(process 4242) is running in {tmp_path / busy};" in err, err


@pytest.mark.parametrize("blocked", [".sweep.lock", "summary.json", "figure3.png", "run"])
def test_a_folder_where_a_file_goes_stops_the_sweep_with_one_line_and_keeps_the_saved_runs(
        tmp_path, capsys, blocked):
    argv = [*TINY_JOB[:5], "2", *TINY_JOB[6:], "--results-dir", str(tmp_path)]  # 2 seeds
    config = prepare.sweep_config(None, 3)
    runs_of = [sweep.result_file(tmp_path, runs.make_task("Pendulum", "random", s, config))
               for s in (0, 1)]
    path = runs_of[1] if blocked == "run" else tmp_path / blocked
    path.mkdir()
    assert reproduce.main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"cannot write {path}: Is a directory; ") and err.count("\n") == 1, err
    saved = {".sweep.lock": 0, "run": 1}.get(blocked, 2)
    assert f"{saved} of 2 runs are saved in {tmp_path} and kept" in err or blocked != "run"
    assert "kept; run the same command again" in err
    path.rmdir()
    assert reproduce.main(argv) == 0
    assert f"2 runs: {saved} already saved" in capsys.readouterr().out


@pytest.mark.parametrize("error", [RuntimeError, ValueError])
def test_an_error_raised_after_a_stop_is_reported_as_the_stop(error, tmp_path, capsys,
                                                              monkeypatch):
    def stopped_then_failed(*args, **kwargs):  # the stop lands inside a class being created
        try:                                     # by an import, and CPython turns it into
            os.kill(os.getpid(), signal.SIGTERM)  # "RuntimeError: Error calling __set_name__"
            time.sleep(5)
        except KeyboardInterrupt as stop:
            raise error("Error calling __set_name__") from stop
    monkeypatch.setattr(figure3, "run_experiment", stopped_then_failed)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = reproduce.main(["--methods", "random", "--seeds", "1", "--episodes", "2",
                               "--results-dir", str(tmp_path)])
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        threading.excepthook = threading.__excepthook__
    err = capsys.readouterr().err
    assert code == 143 and err.startswith("interrupted (SIGTERM)") and err.count("\n") == 1


def test_a_damaged_demonstration_file_is_a_usage_error_naming_it_and_the_remedy(
        tmp_path, monkeypatch, capsys):  # which damages are caught: test_experts.py
    shutil.copytree(REPO / "data", tmp_path / "data")
    monkeypatch.setattr(experts, "expert_file",
                        lambda setting, data_dir=None: tmp_path / "data" / f"experts_{setting}.npz")
    monkeypatch.setattr(experts, "train_expert", lambda *a, **k: pytest.fail("expert trained"))
    path = tmp_path / "data" / "experts_pendulum-length.npz"
    path.write_bytes(path.read_bytes()[:300])
    err = usage_error(["--settings", "pendulum-length", "--methods", "scotil", "--seeds", "1",
                       "--episodes", "3", "--results-dir", str(tmp_path / "r")], capsys)
    assert str(path) in err and "--regenerate-experts" in err
    assert not list((tmp_path / "r").glob("*.npz"))


# --- Real processes: a copy of the repository, so that edits elsewhere change nothing here -
def copy_repository(folder):
    """The script, the root modules, experiment/ and data/ of this repository in `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    for path in REPO.glob("*.py"):
        shutil.copy(path, folder)
    for sub in ("experiment", "data"):
        shutil.copytree(REPO / sub, folder / sub, ignore=shutil.ignore_patterns("__pycache__"))
    return folder


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    return copy_repository(tmp_path_factory.mktemp("repo"))


def command(copy, results, *options):
    return [sys.executable, "-u", str(copy / "reproduce.py"), *options, "--results-dir", str(results)]


def env_of(copy):
    return {**os.environ, "PYTHONPATH": str(copy), "MPLBACKEND": "Agg"}


def test_the_script_is_imported_by_no_module_and_loads_each_project_module_once():
    done = subprocess.run([sys.executable, "-X", "importtime", str(REPO / "reproduce.py"), "--help"],
                          cwd=REPO, env=env_of(REPO), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    loaded = [line.rsplit("|", 1)[1].strip() for line in done.stderr.splitlines()
              if line.startswith("import time:")]
    ours = {p.stem for p in REPO.glob("*.py")} | {p.stem for p in (REPO / "experiment").glob("*.py")}
    project = [name.rsplit(".", 1)[-1] for name in loaded if name.split(".")[0] in ours | {"experiment"}]
    assert "reproduce" not in project  # the script runs as __main__ only
    assert {"runs", "figure3", "smmotil"} <= set(project) and len(project) == len(set(project)), project


@pytest.mark.slow
def test_a_rerun_redoes_only_the_runs_whose_code_changed_and_names_the_file(tmp_path):
    repo, results = copy_repository(tmp_path / "copy"), tmp_path / "results"

    def sweep_once(*edits):
        for name, change in edits:
            (repo / name).write_text(change((repo / name).read_text()))
        done = subprocess.run(command(repo, results, "--settings", "pendulum-length", "--methods",
                                      "scotil", "random", "--seeds", "1", "--episodes", "2",
                                      "--workers", "1"),
                              cwd=repo, env=env_of(repo), capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        summary = json.loads((results / "summary.json").read_text())
        return done.stdout, summary["settings"]["pendulum-length"]["methods"]

    out, first = sweep_once()
    assert "2 runs: 0 already saved, 2 to compute" in out
    out, same = sweep_once(*[(name, lambda text: text.replace('"""', '"""An edited docstring. ', 1)
                              + "\n# a comment\n")  # no code changed
                             for name in ("smmotil.py", "experiment/runs.py", "envs.py", "dqn_numpy.py")])
    assert "2 runs: 2 already saved, 0 to compute" in out and "recomputing" not in out and same == first
    out, edited = sweep_once(("smmotil.py", lambda text: text + (  # the edit: every reward doubled
        "\n_cost_to_reward = cost_to_reward\n\n\ndef cost_to_reward(*args, **kwargs):\n"
        "    return 2 * _cost_to_reward(*args, **kwargs)\n")))
    header = out.index("2 runs: 1 already saved, 1 to compute")
    assert out.index("recomputing pendulum-length__scotil__seed000: smmotil.py changed") > header
    assert out.count("recomputing") == 1  # the control never calls smmotil.py
    assert edited["random"] == first["random"] and first["scotil"]["mean_imitation_reward_per_step"] > 0
    assert edited["scotil"]["mean_imitation_reward_per_step"] == pytest.approx(
        2 * first["scotil"]["mean_imitation_reward_per_step"], rel=1e-9)  # no learning in 2 episodes
    assert len(list(results.glob("pendulum-length__scotil__seed000__*.npz"))) == 2
    out, again = sweep_once(("reproduce.py", lambda text: text.replace('print(f"done in ',
                                                                       'print(f"finished in ')))
    assert "finished in" in out and "2 runs: 2 already saved, 0 to compute" in out  # in no run's key
    assert again == edited
    out, reverted = sweep_once(("smmotil.py", lambda text: text.split("\n_cost_to_reward = ")[0]))
    assert "2 runs: 2 already saved, 0 to compute" in out and reverted == first
    out, _ = sweep_once(("dqn_numpy.py", lambda text: text.replace("gamma: float = 0.99",
                                                                   "gamma: float = 0.98", 1)))
    reasons = sorted(line for line in out.splitlines() if line.startswith("recomputing"))
    assert reasons == ["recomputing Pendulum__random__seed000: dqn_numpy.py changed",
                       "recomputing pendulum-length__scotil__seed000: dqn_numpy.py changed; "
                       "inputs changed: dqn.gamma"], out  # random plays with no DQNConfig


def group_members(pgid):
    """PIDs of live (non-zombie) processes in process group `pgid` (Linux /proc)."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):  # a process that ended meanwhile
            state, _, group = stat.read_bytes().rsplit(b")", 1)[1].split()[:3]
            members += [int(stat.parent.name)] * (state != b"Z" and int(group) == pgid)
    return members


def wait_until(condition, seconds, what):
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.005)


def start(cmd, env, until):
    """Start `cmd` in its own session; return once `until(proc)` holds (within 30 s)."""
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    wait_until(lambda: proc.poll() is None and until(proc), 30, "it did not start")
    return proc


def printed(text):
    """An `until` for `start`: stdout has a line containing `text`."""
    return lambda proc: text in (proc.stdout.readline() or pytest.fail(proc.stderr.read()))


def importing(proc):  # reproduce.py is importing its modules once numpy is mapped
    return "_multiarray_umath" in Path(f"/proc/{proc.pid}/maps").read_text()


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
    assert "Traceback" not in err and code == 128 + signum, (code, err)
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
    return results


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("phase, delay", [("import", 0.0), ("closing", 0.0), ("closing", 0.15),
                                          ("closing", 0.3)])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_command_imports_or_closes_exits_with_one_line(
        copy, saved_sweep, tmp_path, phase, delay, signum):
    if phase == "import":
        proc = start(command(copy, tmp_path, *TINY_JOB), env_of(copy), importing)
    else:  # then the summary, summary.json, matplotlib's import, the figures
        proc = start(command(copy, saved_sweep, *CLOSING_JOB), env_of(copy),
                     printed("already saved, 0 to compute"))
    time.sleep(delay)
    proc.send_signal(signum)
    code, err = stopped(proc)
    assert_one_line(code, err, signum)
    if phase == "closing":
        assert "nothing was half-written" in err
        assert not list(saved_sweep.glob(f".*{sweep.TMP_SUFFIX}"))
        json.loads((saved_sweep / "summary.json").read_text())  # whole, old or new


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("signum, to_group, twice", [
    (signal.SIGINT, True, False),    # Ctrl-C in a terminal: the whole foreground group
    (signal.SIGINT, True, True),     # Ctrl-C twice
    (signal.SIGTERM, False, False),  # kill PID: the parent only
    (signal.SIGTERM, True, False),   # kill -- -PGID: the whole group
    (signal.SIGTERM, True, True),
    (signal.SIGKILL, False, False),  # kill -9 PID: no handler runs; the workers see it
])
def test_a_signal_mid_run_stops_the_sweep_with_one_line_and_no_worker_left(
        copy, tmp_path, signum, to_group, twice):
    proc = start(command(copy, tmp_path, "--settings", "pendulum-length", "--methods", "scotil",
                         "smmotil", "--seeds", "2", "--episodes", "300", "--workers", "2"),
                 env_of(copy), printed("to compute"))  # runs of ~10 s each
    wait_until(lambda: len(group_members(proc.pid)) >= 3, 20, "the parent and 2 workers")
    begin = time.monotonic()
    send = (lambda: os.killpg(proc.pid, signum)) if to_group else (lambda: proc.send_signal(signum))
    send()
    if twice:
        time.sleep(0.05)
        send()
    code, err = stopped(proc, 15)
    assert time.monotonic() - begin < 15
    try:
        wait_until(lambda: not group_members(proc.pid), 5, "a worker outlived the stopped sweep")
    finally:
        if group_members(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    if signum == signal.SIGKILL:
        return
    assert "Traceback" not in err and not list(tmp_path.glob(f".*{sweep.TMP_SUFFIX}")), err
    if twice:  # the second signal ends it at once: 128 + signum, or by the signal itself
        # when it lands in the interpreter's exit (a shell shows 128 + signum for both)
        assert code in (128 + signum, -signum) and err.count("\n") <= 1, (code, err)
    else:
        assert_one_line(code, err, signum)
        assert f"0 of 4 runs are saved in {tmp_path}; run the same command again to resume" in err


@pytest.fixture
def busy_machine():
    """Three CPU-busy processes beside the test (each ends by itself within 60 s)."""
    busy = [subprocess.Popen([sys.executable, "-c", "import time\nend = time.time() + 60\n"
                              "while time.time() < end: pass"]) for _ in range(3)]
    yield
    for proc in busy:
        proc.kill()
        proc.wait()


def handles_sigterm(proc):  # the script's first statements have run: its handler is set
    status = Path(f"/proc/{proc.pid}/status").read_text()
    caught = int(next(line for line in status.splitlines() if line.startswith("SigCgt:")).split()[1], 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.04, 0.08, 0.16])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_from_the_scripts_first_statement_on_exits_with_one_line_under_load(
        copy, tmp_path, busy_machine, signum, delay):
    proc = start(command(copy, tmp_path, *TINY_JOB), env_of(copy), handles_sigterm)
    time.sleep(delay)
    proc.send_signal(signum)
    assert_one_line(*stopped(proc), signum)


def reached_the_script(err):
    """Whether the signal reached `python -X importtime reproduce.py` once the script ran:
    a module import ended after `site`'s (the last import of Python's own start-up), and
    Python did not report losing the signal while it looked at the script's path."""
    names = [line.rsplit("|", 1)[1].strip() for line in err.splitlines()
             if line.startswith("import time:")]
    return ("site" in names and names.index("site") < len(names) - 1
            and "Failed checking if argv[0] is an import path entry" not in err)


@LINUX
@pytest.mark.slow
@pytest.mark.parametrize("load", [0, 3])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_any_instant_after_pythons_start_up_exits_with_one_line(
        copy, tmp_path, signum, load):
    # a grid of delays after Python's start-up has imported `site`, 1 ms apart while the
    # script's first imports run; a signal that still came before the script's first
    # statement (while Python compiles it) is out of its reach, and is not judged
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    outcomes = []
    try:
        for delay in [ms / 1000 for ms in [*range(0, 30), *range(30, 301, 15)]]:
            proc = subprocess.Popen([sys.executable, "-X", "importtime", *command(copy, tmp_path,
                                     *TINY_JOB)[1:]], env=env_of(copy), start_new_session=True,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            lines = [proc.stderr.readline()]
            while lines[-1] and not lines[-1].rstrip().endswith("| site"):
                lines.append(proc.stderr.readline())
            time.sleep(delay)
            proc.send_signal(signum)
            code, err = stopped(proc)
            outcomes.append((delay, code, "".join(lines) + err))
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    judged = [(delay, code, "".join(line for line in err.splitlines(keepends=True)
                                    if not line.startswith("import time:")))
              for delay, code, err in outcomes if reached_the_script(err)]
    for delay, code, err in judged:
        assert "Traceback" not in err and code == 128 + signum, (delay, code, err)
        assert_one_line(code, err, signum)
    assert sum("while starting" in err for _, _, err in judged) >= 10  # the grid met the imports


@LINUX
@pytest.mark.slow
def test_a_full_disk_stops_the_command_with_one_line_and_the_rerun_reuses_the_saved_runs(
        copy, tmp_path):
    import resource

    argv = command(copy, tmp_path, "--settings", "pendulum-length", "--methods", "random",
                   "scotil", "--seeds", "2", "--episodes", "3", "--workers", "1")
    done = subprocess.run(argv, env=env_of(copy), capture_output=True, text=True, timeout=120,
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (8000,) * 2))
    # files of 8 kB at most: the controls' runs (2 kB) fit, an imitation run (20 kB) does not
    assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
    assert re.match(rf"cannot write {tmp_path}/pendulum-length__scotil__seed00\d__\w+\.npz: File "
                    rf"too large; 2 of 4 runs are saved in {tmp_path} and kept", done.stderr)
    done = subprocess.run(argv, env=env_of(copy), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "4 runs: 2 already saved, 2 to compute" in done.stdout
