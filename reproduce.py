"""Reproduce Figure 3 of [1] from the command line: `python reproduce.py --help`.

The script that runs the experiment package: its options, where each job writes, and the
order of work. Every check comes before any work: the options, then the results and
figures folders, then the folder's lock, then the expert demonstrations (a damaged file is
named with its remedy); only then are experts trained and runs computed. `main` wraps all
of it in sweep.interruptible, so a signal at any moment ends the command with one line and
exit status 130 (SIGINT) or 143 (SIGTERM). Imported by nobody: the experiment itself is
experiment/runs.py and experiment/figure3.py, the studies experiment/studies.py; where a
job writes and what a stop keeps is stated in docs/SWEEP.md.

    python reproduce.py --quick     (3 seeds x 100 episodes, into results/quick)
    python reproduce.py             (the full reproduction; writes figures/)

References: [1] I. Sebag, S. Cohen, M. P. Deisenroth, On Combining Expert Demonstrations in
Imitation Learning via Optimal Transport, arXiv:2307.10810.
"""

import os
import signal
import sys

if __name__ == "__main__":  # a stop while the modules below load: one line, no traceback
    def _stop_while_starting(signum, frame):
        os.write(2, f"interrupted ({signal.Signals(signum).name}) while starting; nothing "
                    f"was written\n".encode())
        os._exit(128 + signum)

    for _signal in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_signal, _stop_while_starting)

import argparse
import dataclasses
import hashlib
import json
import time
from pathlib import Path

from experiment import experts, figure3, regime, runs, stats, studies, sweep

QUICK = {"seeds": 3, "episodes": 100}
"""`--quick`: the reduced sweep for a first look and for CI."""
FULL = {"seeds": 10, "episodes": runs.ExperimentConfig.episodes}
"""The full default reproduction: the only sweep that writes the committed figures/."""
JOBS = ("figure3", "quick", "sensitivity", "targets", "regime", "animations")


def parser():
    """The argparse parser of reproduce.py."""
    p = argparse.ArgumentParser(
        prog="reproduce.py", allow_abbrev=False,
        description="Reproduce Figure 3 of Sebag, Cohen & Deisenroth, arXiv:2307.10810: "
        "SCOTIL vs SMMOTIL imitation of the Table 1 experts, with controls. Ctrl-C stops "
        "it; running the same command again resumes.")
    job = p.add_mutually_exclusive_group()
    job.add_argument("--quick", action="store_true",
                     help=f"reduced sweep ({QUICK['seeds']} seeds, {QUICK['episodes']} "
                     "episodes) into results/quick")
    job.add_argument("--sensitivity", action="store_true",
                     help=f"the sensitivity study ({studies.SENSITIVITY_SEEDS} seeds per cell; "
                     "see --choices) instead of Figure 3")
    job.add_argument("--targets", action="store_true",
                     help="the targets study from the saved runs of the same sweep: where "
                     "each agent ends, nearer the experts' mixture or their barycenter")
    job.add_argument("--regime", action="store_true",
                     help="the regime map: SMMOTIL − SCOTIL against the separation of their "
                     "targets, Figure 3's cells and two knobs that move the targets apart")
    job.add_argument("--animations", action="store_true",
                     help="GIFs of the experts and of a trained SCOTIL and SMMOTIL agent")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"number of seeds (default {FULL['seeds']}, "
                   f"{studies.SENSITIVITY_SEEDS} with --sensitivity)")
    p.add_argument("--episodes", type=int, default=None,
                   help=f"episodes per run (default {FULL['episodes']})")
    p.add_argument("--final-window", type=int, default=None,
                   help="last episodes whose mean true return is a run's final score "
                   f"(default {runs.ExperimentConfig.final_window}, or all episodes when fewer)")
    p.add_argument("--settings", nargs="+", default=list(experts.SETTINGS),
                   choices=list(experts.SETTINGS), help="panels to run (default: all four)")
    p.add_argument("--methods", nargs="+", default=list(runs.RUN_KINDS),
                   choices=list(runs.RUN_KINDS), help="methods and controls to run (default: all)")
    p.add_argument("--choices", nargs="+", default=list(studies.SENSITIVITY),
                   choices=list(studies.SENSITIVITY),
                   help="with --sensitivity: the choices to vary (default: all)")
    p.add_argument("--workers", type=int, default=os.cpu_count(),
                   help="processes of the pool (default: the machine's cores; capped at the "
                   "number of runs to compute)")
    p.add_argument("--results-dir", type=Path, default=None,
                   help="where runs and summaries go (default: a folder of results/ named "
                   "for the job; docs/SWEEP.md)")
    p.add_argument("--figures-dir", type=Path, default=None,
                   help="where the figures go (default: figures/ for the full default jobs, "
                   "else the results dir)")
    p.add_argument("--regenerate-experts", action="store_true",
                   help="retrain the experts of --settings and overwrite data/experts_*.npz")
    p.add_argument("--experts-only", action="store_true",
                   help="stop after loading (or retraining) the experts; prints their table")
    return p


def full_default(job, seeds, episodes, settings, kinds):
    """True for the jobs whose output is committed in figures/: the full reproduction,
    sensitivity study, targets study and animations with every option at its default."""
    defaults = {
        "figure3": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "targets": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "regime": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "sensitivity": (studies.SENSITIVITY_SEEDS, FULL["episodes"], list(experts.SETTINGS),
                        list(studies.SENSITIVITY)),
        "animations": (seeds, FULL["episodes"], list(studies.ANIMATED), list(kinds)),
    }
    return defaults.get(job) == (seeds, episodes, list(settings), list(kinds))


def paths(job, seeds, episodes, settings, kinds, results_dir=None, figures_dir=None):
    """Where a job writes: (results_dir, figures_dir), as docs/SWEEP.md's table says; a
    custom job's folder is named by a digest of its options, so that rerunning the same
    command finds and resumes it."""
    full = full_default(job, seeds, episodes, settings, kinds)
    if results_dir is None:
        if full or job == "quick":
            results_dir = figure3.RESULTS_DIR / ("full" if full else "quick")
        else:
            job_key = "figure3" if job in ("targets", "regime") else job  # Figure 3's runs
            key = json.dumps([job_key, seeds, episodes, list(settings), list(kinds)])
            results_dir = figure3.RESULTS_DIR / f"custom-{hashlib.sha256(key.encode()).hexdigest()[:8]}"
    if figures_dir is None:
        figures_dir = figure3.FIGURES_DIR if full else results_dir
    return Path(results_dir), Path(figures_dir)


def run(argv=None):
    """Parse `argv`, check everything, then do the job. Returns the exit status."""
    p = parser()
    args = p.parse_args(argv)
    try:
        return _run(args)
    except (RuntimeError, ValueError, TypeError) as err:
        if sweep.stopping():  # an error the stop caused (inside an import, say): the stop's line
            raise
        if isinstance(err, RuntimeError):  # a busy results dir, or runs that failed
            print(err, file=sys.stderr)
            return 1
        p.error(str(err))  # bad option values or data: a usage error


def _run(args):
    job = next((j for j in JOBS[1:] if getattr(args, j)), "figure3")
    preset = QUICK if job == "quick" else FULL
    seeds = args.seeds
    if seeds is None:
        seeds = studies.SENSITIVITY_SEEDS if job == "sensitivity" else preset["seeds"]
    episodes = preset["episodes"] if args.episodes is None else args.episodes
    episodes = sweep.check_int("--episodes", episodes, 1)
    seeds = sweep.check_int("--seeds", seeds, 1)
    workers = sweep.check_int("--workers", args.workers, 1)
    window = runs.ExperimentConfig.final_window if args.final_window is None else args.final_window
    window = sweep.check_int("--final-window", window, 1)
    if args.final_window is None:
        window = min(window, episodes)
    moving = min(runs.ExperimentConfig.moving_window, episodes)
    config = dataclasses.replace(runs.ExperimentConfig(), episodes=episodes,
                                 final_window=window, moving_window=moving)
    settings = args.settings
    if job == "animations" and settings == list(experts.SETTINGS):
        settings = list(studies.ANIMATED)
    kinds = args.choices if job == "sensitivity" else args.methods
    results_dir, figures_dir = paths(job, seeds, episodes, settings, kinds,
                                     args.results_dir, args.figures_dir)
    results_dir = sweep.check_writable("--results-dir", results_dir)
    figures_dir = sweep.check_writable("--figures-dir", figures_dir)
    start = time.perf_counter()
    with sweep.lock(results_dir):
        needs_experts = (args.experts_only or args.regenerate_experts
                         or job not in ("figure3", "quick")
                         or any(m in runs.METHODS for m in args.methods))
        expert_sets = None
        if needs_experts:
            expert_sets = experts.ensure_experts(settings, regenerate=args.regenerate_experts,
                                                 workers=workers)
        if args.experts_only:
            print(stats.format_experts(expert_sets))
            print(f"done in {time.perf_counter() - start:.0f}s")
            return 0
        common = {"results_dir": results_dir, "figures_dir": figures_dir, "config": config,
                  "expert_sets": expert_sets, "workers": workers}
        if job == "animations":
            studies.make_animations(figures_dir, settings, config=config, expert_sets=expert_sets)
            print(f"done in {time.perf_counter() - start:.0f}s; animations: {figures_dir}")
            return 0
        if job == "sensitivity":
            result = studies.run_sensitivity(settings, kinds, seeds, **common)
            table, name = stats.format_sensitivity(result), "sensitivity.json"
        elif job == "targets":
            result = studies.run_targets(settings, seeds, **common)
            table, name = studies.format_targets(result), "targets.json"
        elif job == "regime":
            cells = [c for c in regime.CELLS if c.setting in settings]
            result = regime.run_regime(cells, seeds, **common)
            table, name = regime.format_regime(result), "regime.json"
        else:
            result = figure3.run_experiment(settings, kinds, seeds, **common)
            table, name = stats.format_verdict(result), "summary.json"
    print(table)
    print(f"done in {time.perf_counter() - start:.0f}s; summary: {results_dir / name}; "
          f"figures: {figures_dir}")
    return 0


def main(argv=None):
    """`python reproduce.py [--quick] ...`: reproduce Figure 3 (see --help). Returns the exit
    status: 0 done, 1 some runs failed or the results dir is busy, 2 a bad option, 130
    (SIGINT) or 143 (SIGTERM) interrupted, at whatever phase the signal came."""
    try:
        with sweep.interruptible():
            return run(argv)
    except sweep.Interrupted as stop:
        print(stop, file=sys.stderr)
        return stop.exit_code


if __name__ == "__main__":
    sys.exit(main())
