"""Figure 3 of the paper [1]: every panel, method and seed, then the summary, then the figure.

`run_experiment` is the whole reproduction, read top-down: one task per (panel, method,
seed) from runs.make_task, all run by sweep.run_tasks (saved, resumed, reused), then
stats.summarize and figures.plot_figure3. `Sweep` and `prepared` are the set-up that every
sweep shares (this one and the studies): arguments checked (`sweep_config`, `check_size`),
results and figures dirs locked, experts loaded, in that order.

Paper map (section -> function)
    Sec. 4, Table 1: experts and their demonstrations -> experts.ensure_experts
    Figure 3: 4 panels x 10 seeds, mean +- std          -> run_experiment, figures.plot_figure3
    "SMMOTIL's mean rewards are constantly higher"     -> stats.summarize (bootstrap interval)
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from pathlib import Path

from experiment import experts, figures, runs, stats, sweep

REPO_DIR = Path(__file__).resolve().parent.parent
"""The repository's root: every default path hangs off it, never off the working directory."""
RESULTS_DIR = REPO_DIR / "results"
"""Saved runs and the summaries of every sweep but the full one (not committed)."""
FIGURES_DIR = REPO_DIR / "figures"
"""The committed figures and summary of the full default reproduction."""
RUN_BYTES = 64 * 1024
"""Memory a sweep holds per run besides its per-episode numbers: the run's description
(about 3 KiB) and its result's other arrays (the greedy states, up to about 50 KiB)."""
EPISODE_BYTES = 24
"""Memory per episode of a run: its return, length and imitation return (8 bytes each)."""
BOOTSTRAP_BYTES = 32
"""Memory of the summary's bootstrap per resample and seed (two index arrays and values)."""
ANNOUNCE_RUNS = 10_000
"""From this many runs on, a line says that the runs are being described before the first
progress line (about a millisecond each)."""


def sweep_config(config=None, episodes=None, final_window=None):
    """The config of a sweep: `config` (default ExperimentConfig()) with `episodes` and
    `final_window` applied, when given. A window left at its default (30 final episodes,
    a 10-episode moving mean) shortens to a shorter run; one chosen longer than the run
    is refused (ValueError naming it). The command line and the library share this rule."""
    if config is not None and not isinstance(config, runs.ExperimentConfig):
        raise TypeError(f"config must be an ExperimentConfig or None, got "
                        f"{type(config).__name__}")
    config = runs.ExperimentConfig() if config is None else config
    changes, default = {}, runs.ExperimentConfig()
    if episodes is not None:
        changes["episodes"] = sweep.check_int("episodes", episodes, 1)
    if final_window is not None:
        changes["final_window"] = sweep.check_int("final_window", final_window, 1)
    for name in ("final_window", "moving_window"):
        if name not in changes and getattr(config, name) == getattr(default, name):
            changes[name] = min(getattr(config, name), changes.get("episodes", config.episodes))
    return dataclasses.replace(config, **changes)


def check_size(runs_per_seed, seeds, config, names="seeds and episodes"):
    """Refuse, before any work, a sweep of `runs_per_seed` x `seeds` runs of
    ``config.episodes`` episodes that cannot fit in this machine's memory: the sweep holds
    every run's description and result (RUN_BYTES + EPISODE_BYTES per episode each) and
    the summary's bootstrap (BOOTSTRAP_BYTES per resample and seed). ValueError naming
    `names` otherwise."""
    n_runs = runs_per_seed * seeds
    needed = (n_runs * (RUN_BYTES + EPISODE_BYTES * config.episodes)
              + BOOTSTRAP_BYTES * config.bootstrap_samples * seeds)
    sweep.check_fits(names, needed, f"{n_runs:,} runs of {config.episodes:,} episodes "
                     f"(about {RUN_BYTES // 1024} KiB + {EPISODE_BYTES} bytes per episode "
                     f"each, all held until the summary)")


@dataclasses.dataclass(frozen=True)
class Sweep:
    """The arguments every sweep takes besides what it sweeps over; `prepared` checks them."""

    seeds: object = 10
    """An int n (seeds 0..n-1) or a list of distinct ints >= 0."""
    episodes: object = None
    """Episodes per run; None: the config's."""
    executor: object = None
    """Any concurrent.futures.Executor; None: a process pool of `workers` (sweep.pool)."""
    workers: object = None
    """Processes of the default pool; None: the machine's cores."""
    results_dir: object = RESULTS_DIR
    """Where the runs and the study's JSON go; one sweep at a time (sweep.lock)."""
    figures_dir: object = None
    """Where the JSON and figures go too; None: results_dir."""
    config: object = None
    """A runs.ExperimentConfig; None: its defaults."""
    expert_sets: object = None
    """dict setting -> experts.ExpertSet; None: the cached demonstrations (trained if missing)."""
    progress: object = print
    """Called with each progress line."""

    def run_all(self, tasks):
        """``(results, computed)`` of sweep.run_tasks on this (checked) sweep's folder, pool
        and progress lines; a study needs every run, so a failed run raises RuntimeError."""
        results, failures, computed = sweep.run_tasks(tasks, self.results_dir, self.executor,
                                                      self.workers, self.progress,
                                                      runs.final_score(self.config))
        if failures:
            raise RuntimeError("runs failed: " + "; ".join(map(str, failures)))
        return results, computed


@contextlib.contextmanager
def prepared(settings, sweep_args, experts_needed=True, runs_per_seed=None):
    """A sweep's set-up, checks first: `sweep_args` (a Sweep) checked (its size against
    the memory with check_size, `runs_per_seed` defaulting to every kind of run in each of
    `settings`), then its results and figures dirs locked, then its demonstrations loaded
    (the missing ones trained) and checked against `settings`. Yields the checked Sweep:
    seeds a list, config from sweep_config, both folders Paths, expert_sets loaded when
    `experts_needed`."""
    a = sweep_args
    config = sweep_config(a.config, a.episodes)
    n_seeds = len(a.seeds) if isinstance(a.seeds, (list, tuple, range)) else a.seeds
    if isinstance(n_seeds, int) and not isinstance(n_seeds, bool) and n_seeds > 0:
        check_size(runs_per_seed or len(settings) * len(runs.RUN_KINDS), n_seeds, config)
    seeds = sweep.check_seeds("seeds", a.seeds)
    results_dir, figures_dir = sweep.check_sweep_args(a.executor, a.progress, a.results_dir,
                                                      a.figures_dir)
    checked = dataclasses.replace(a, seeds=seeds, config=config, results_dir=results_dir,
                                  figures_dir=figures_dir)
    with sweep.lock(results_dir, a.progress), sweep.lock(figures_dir, a.progress):
        if experts_needed:
            expert_sets = a.expert_sets
            if expert_sets is None:
                expert_sets = experts.ensure_experts(settings, executor=a.executor,
                                                     workers=a.workers, progress=a.progress)
            runs.check_expert_sets(expert_sets, settings)
            checked = dataclasses.replace(checked, expert_sets=expert_sets)
        yield checked


def run_experiment(settings=tuple(experts.SETTINGS), methods=runs.RUN_KINDS, seeds=10,
                   episodes=None, executor=None, results_dir=RESULTS_DIR, figures_dir=None,
                   config=None, expert_sets=None, progress=print, workers=None):
    """Run the reproduction of Figure 3 and summarise it.

    Every run is a pure function of its `runs.run_spec`, computed on `executor` (any
    Executor; default: a process pool of `workers`) and saved to `results_dir` as it
    arrives; a run saved from the same spec and the same code is reused (docs/SWEEP.md).
    One sweep at a time may use a results dir or a figures dir. ``summary.json`` goes to
    results_dir and figures_dir (default: results_dir), with the PNGs of Figure 3.
    `episodes` shortens the default windows as sweep_config says.

    Returns the summary dict (stats.summarize, plus the config, the code digests, the
    failures and the wall time). Raises RuntimeError, after every other run is saved, when
    some runs crashed; sweep.SaveFailed at the first file that cannot be written;
    sweep.Interrupted on Ctrl-C or SIGTERM.
    """
    settings = sweep.check_names("settings", settings, experts.SETTINGS)
    methods = sweep.check_names("methods", methods, runs.RUN_KINDS)
    args = Sweep(seeds=seeds, episodes=episodes, executor=executor, workers=workers,
                 results_dir=results_dir, figures_dir=figures_dir, config=config,
                 expert_sets=expert_sets, progress=progress)
    with prepared(settings, args, any(m in runs.METHODS for m in methods),
                  len(settings) * len(methods)) as sw:
        start = time.perf_counter()
        if len(settings) * len(methods) * len(sw.seeds) >= ANNOUNCE_RUNS:
            sw.progress(f"describing {len(settings) * len(methods) * len(sw.seeds):,} runs, "
                        f"then looking for their saved files in {sw.results_dir}")
        code = {m: sweep.code_digests(runs.code_files(m)) for m in methods}  # once per sweep
        tasks = {}
        for setting in settings:
            for method in methods:
                imitation = method in runs.METHODS
                group = setting if imitation else experts.SETTINGS[setting][0]  # controls: per env
                for seed in sw.seeds:
                    tasks[group, method, seed] = runs.make_task(
                        group, method, seed, sw.config, sw.expert_sets[setting] if imitation
                        else None, code=code[method])
        results, failures, computed = sweep.run_tasks(tasks, sw.results_dir, sw.executor,
                                                      sw.workers, sw.progress,
                                                      runs.final_score(sw.config))
        panels = {}
        for setting in settings:
            panel_runs = {}
            for method in methods:
                group = setting if method in runs.METHODS else experts.SETTINGS[setting][0]
                panel_runs[method] = [results[group, method, seed] for seed in sw.seeds
                                      if (group, method, seed) in results]
            panels[setting] = {"env": experts.SETTINGS[setting][0], "runs": panel_runs}
        summary = stats.summarize(panels, sw.seeds, sw.config)
        summary["config"] = sweep.canonical(dataclasses.asdict(sw.config))
        summary["code"] = sweep.code_digests(runs.code_files("smmotil"))
        summary["failures"] = [[*key, error] for key, error in failures]
        summary["computed_runs"] = computed                # runs computed by this call, and
        summary["seconds"] = time.perf_counter() - start  # its wall time
        sweep.write_json(summary, (sw.results_dir, sw.figures_dir), "summary.json")
        figures.plot_figure3(summary, sw.figures_dir)
    if failures:
        raise RuntimeError("runs failed (group, method, seed, error): "
                           + "; ".join(map(str, failures)))
    return summary
