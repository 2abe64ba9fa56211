"""A sweep's set-up, shared by Figure 3 and every study: what is swept besides its cells.

Figure 3 (figure3.run_experiment) and the studies (studies.run_sensitivity and run_targets,
regime.run_regime) take one `Sweep`: the seeds, the episodes, the pool, the folders, the
config, the demonstrations and the progress lines. Each study enters `prepared`, which
checks the Sweep (its size against the memory with `check_size`, its config by
`sweep_config`), locks its results and figures dirs, and loads the demonstrations, in that
order, before any run.

    sweep_config, check_size  -- a sweep's config and its memory check (the command line's too)
    Sweep, prepared           -- the arguments of every study, checked; its set-up; its runs
                                 and its JSON and figure written (Sweep.run_all, Sweep.write)
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from pathlib import Path

from experiment import experts, runs, sweep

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


def sweep_config(config=None, episodes=None, final_window=None):
    """The config of a sweep: `config` (default ExperimentConfig()) with `episodes` and
    `final_window` applied, when given. A window at its default shortens to a shorter run,
    as runs.ExperimentConfig says; one chosen longer than the run is refused (ValueError
    naming it). The command line and the library share this rule."""
    if config is not None and not isinstance(config, runs.ExperimentConfig):
        raise TypeError(f"config must be an ExperimentConfig or None, got "
                        f"{type(config).__name__}")
    config = runs.ExperimentConfig() if config is None else config
    changes = {}
    if episodes is not None:
        changes["episodes"] = sweep.check_int("episodes", episodes, 1)
    if final_window is not None:
        changes["final_window"] = sweep.check_int("final_window", final_window, 1)
        n = changes.get("episodes", config.episodes)
        if final_window > n:  # chosen, not the default: never shortened
            raise ValueError(f"final_window must be <= episodes ({n}), got {final_window}; "
                             f"lower final_window or raise episodes")
    return dataclasses.replace(config, **changes)


def check_size(runs_per_seed, seeds, config, names="seeds and episodes"):
    """Refuse, before any work, a sweep of `runs_per_seed` x `seeds` runs of
    ``config.episodes`` episodes that cannot fit in this machine's memory: the sweep holds
    every run's description and result (RUN_BYTES + EPISODE_BYTES per episode each) and
    the summary's bootstrap (BOOTSTRAP_BYTES per resample and seed). ValueError naming
    `names` otherwise."""
    n_runs = runs_per_seed * seeds
    sweep.check_fits(names, {
        f"{n_runs:,} runs of {config.episodes:,} episodes (about {RUN_BYTES // 1024} KiB + "
        f"{EPISODE_BYTES} bytes per episode each, all held until the summary)":
            n_runs * (RUN_BYTES + EPISODE_BYTES * config.episodes),
        f"the summary's bootstrap ({BOOTSTRAP_BYTES} bytes per resample and seed)":
            BOOTSTRAP_BYTES * config.bootstrap_samples * seeds})


@dataclasses.dataclass(frozen=True)
class Sweep:
    """The arguments every study takes besides what it sweeps over; `prepared` checks them."""

    seeds: object = None
    """An int n (seeds 0..n-1) or a list of distinct ints >= 0; None: the study's default
    (10; the sensitivity study's 6)."""
    episodes: object = None
    """Episodes per run; None: the config's."""
    executor: object = None
    """Any concurrent.futures.Executor; None: a process pool of `workers` (sweep.pool)."""
    workers: object = None
    """Processes of the default pool; None: the machine's cores."""
    results_dir: object = RESULTS_DIR / "full"
    """Where the runs and the study's JSON go; one sweep at a time (sweep.lock). The
    default holds the full reproduction's runs, which every study reuses."""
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
        results, failures, computed = self.run_some(tasks)
        if failures:
            raise RuntimeError("runs failed: " + "; ".join(map(str, failures)))
        return results, computed

    def run_some(self, tasks):
        """``(results, failures, computed)`` of sweep.run_tasks on this (checked) sweep's
        folder, pool and progress lines, each finished run's line noting its final score."""
        return sweep.run_tasks(tasks, self.results_dir, self.executor, self.workers,
                               self.progress, runs.final_note(self.config))

    def write(self, study, name, plot, computed, start):
        """Finish a study: record in `study` the runs this call computed and its wall time
        since `start` (a time.perf_counter), write it as `name` to results_dir and
        figures_dir, and draw it in figures_dir with `plot` (a figures function)."""
        study["computed_runs"] = computed
        study["seconds"] = time.perf_counter() - start
        sweep.write_json(study, (self.results_dir, self.figures_dir), name)
        plot(study, self.figures_dir)


@contextlib.contextmanager
def prepared(settings, sweep_args, experts_needed=True, runs_per_seed=None, seeds=10):
    """A study's set-up, checks first: `sweep_args` (a Sweep, or None for Sweep()) checked
    (its size against the memory with check_size, `runs_per_seed` defaulting to every kind
    of run in each of `settings`; `seeds` when its seeds are None), then its results and
    figures dirs locked, then its demonstrations loaded (the missing ones trained) and
    checked against `settings`. Yields the checked Sweep: seeds a list, config from
    sweep_config, both folders Paths, expert_sets loaded when `experts_needed`."""
    a = Sweep() if sweep_args is None else sweep_args
    if not isinstance(a, Sweep):
        raise TypeError(f"sweep_args must be a prepare.Sweep or None, got {type(a).__name__}")
    if a.seeds is None:
        a = dataclasses.replace(a, seeds=seeds)
    config = sweep_config(a.config, a.episodes)
    n_seeds = len(a.seeds) if isinstance(a.seeds, (list, tuple, range)) else a.seeds
    if isinstance(n_seeds, int) and not isinstance(n_seeds, bool) and n_seeds > 0:
        check_size(runs_per_seed or len(settings) * len(runs.RUN_KINDS), n_seeds, config)
    checked_seeds = sweep.check_seeds("seeds", a.seeds)
    results_dir, figures_dir = sweep.check_sweep_args(a.executor, a.progress, a.results_dir,
                                                      a.figures_dir)
    checked = dataclasses.replace(a, seeds=checked_seeds, config=config,
                                  results_dir=results_dir, figures_dir=figures_dir)
    with sweep.lock(results_dir, a.progress), sweep.lock(figures_dir, a.progress):
        if experts_needed:
            expert_sets = a.expert_sets
            if expert_sets is None:
                expert_sets = experts.ensure_experts(settings, executor=a.executor,
                                                     workers=a.workers, progress=a.progress)
            runs.check_expert_sets(expert_sets, settings)
            checked = dataclasses.replace(checked, expert_sets=expert_sets)
        yield checked
