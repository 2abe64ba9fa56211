"""Figure 3 of the paper [1]: every panel, method and seed, then the summary, then the figure.

`run_experiment` is the whole reproduction, read top-down: one task per (panel, method,
seed) from runs.make_task, all run by sweep.run_tasks (saved, resumed, reused), then
stats.summarize and figures.plot_figure3. `Sweep` and `prepared` are the set-up that every
sweep shares (this one and the studies): arguments checked, results dir locked, experts
loaded, in that order.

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


@contextlib.contextmanager
def prepared(settings, sweep_args, experts_needed=True):
    """A sweep's set-up, checks first: `sweep_args` (a Sweep) checked, its results dir
    locked, then its demonstrations loaded (the missing ones trained) and checked against
    `settings`. Yields the checked Sweep: seeds a list, config an ExperimentConfig with
    `episodes` applied, both folders Paths, expert_sets loaded when `experts_needed`."""
    a = sweep_args
    if a.config is not None and not isinstance(a.config, runs.ExperimentConfig):
        raise TypeError(f"config must be an ExperimentConfig or None, got "
                        f"{type(a.config).__name__}")
    config = runs.ExperimentConfig() if a.config is None else a.config
    if a.episodes is not None:
        config = dataclasses.replace(config, episodes=sweep.check_int("episodes", a.episodes, 1))
    results_dir, figures_dir = sweep.check_sweep_args(a.executor, a.progress, a.results_dir,
                                                      a.figures_dir)
    checked = dataclasses.replace(a, seeds=sweep.check_seeds("seeds", a.seeds), config=config,
                                  results_dir=results_dir, figures_dir=figures_dir)
    with sweep.lock(results_dir, a.progress):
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
    One sweep at a time may use a results dir. ``summary.json`` goes to results_dir and
    figures_dir (default: results_dir), with the PNGs of Figure 3.

    Returns the summary dict (stats.summarize, plus the config, the code digests, the
    failures and the wall time). Raises RuntimeError, after every other run is saved, when
    some runs crashed; sweep.Interrupted on Ctrl-C or SIGTERM.
    """
    settings = sweep.check_names("settings", settings, experts.SETTINGS)
    methods = sweep.check_names("methods", methods, runs.RUN_KINDS)
    args = Sweep(seeds=seeds, episodes=episodes, executor=executor, workers=workers,
                 results_dir=results_dir, figures_dir=figures_dir, config=config,
                 expert_sets=expert_sets, progress=progress)
    with prepared(settings, args, any(m in runs.METHODS for m in methods)) as sw:
        start = time.perf_counter()
        tasks = {}
        for setting in settings:
            for method in methods:
                imitation = method in runs.METHODS
                group = setting if imitation else experts.SETTINGS[setting][0]  # controls: per env
                for seed in sw.seeds:
                    tasks[group, method, seed] = runs.make_task(
                        group, method, seed, sw.config, sw.expert_sets[setting] if imitation else None)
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
