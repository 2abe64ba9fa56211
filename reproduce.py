"""Reproduce Figure 3 of [1] from the command line: `python reproduce.py --help`.

The script that runs the experiment package: its options, which job reads which (READS),
where each job writes, and the order of work. Every check comes before any work: the
options and the sweep's size before anything is created on disk, then the results and
figures folders and their locks, then the expert demonstrations (a damaged file is named
with its remedy); only then are experts trained and runs computed. From its first
statement on, a signal ends the command with one line and exit status 130 (SIGINT) or 143
(SIGTERM): a handler while the modules load, then `main`'s sweep.interruptible. Imported
by nobody: the experiment itself is experiment/runs.py and experiment/figure3.py, the
studies experiment/studies.py; where a job writes and what a stop keeps is stated in
docs/SWEEP.md.

    python reproduce.py --quick     (3 seeds x 100 episodes, into results/quick)
    python reproduce.py             (the full reproduction; writes figures/)

References: [1] I. Sebag, S. Cohen, M. P. Deisenroth, On Combining Expert Demonstrations in
Imitation Learning via Optimal Transport, arXiv:2307.10810.
"""

if __name__ == "__main__":  # the first statement: a stop from here on gives one line
    # `_signal` is the builtin module under `signal`, already loaded by Python's start-up,
    # so this import runs no code; `import signal` would first load enum, functools and
    # collections (10-25 ms) with no handler yet. Until `main` installs the sweep's
    # handlers, this one ends the command while the modules below load.
    import _signal

    def _stop_while_starting(signum, frame):
        import os  # loaded by Python's start-up too

        name = "SIGINT" if signum == _signal.SIGINT else "SIGTERM"
        os.write(2, f"interrupted ({name}) while starting; nothing was written\n".encode())
        os._exit(128 + signum)

    _signal.signal(_signal.SIGINT, _stop_while_starting)
    _signal.signal(_signal.SIGTERM, _stop_while_starting)

import argparse
import contextlib
import hashlib
import json
import os
import sys
import time
from pathlib import Path

from experiment import experts, figure3, prepare, regime, runs, stats, studies, sweep, weights

QUICK = {"seeds": 3, "episodes": 100}
"""`--quick`: the reduced sweep for a first look and for CI."""
FULL = {"seeds": 10, "episodes": runs.ExperimentConfig.episodes}
"""The full default reproduction: the only sweep that writes the committed figures/."""
JOBS = ("figure3", "quick", "sensitivity", "targets", "regime", "weights", "animations")
_ANY = {"--workers", "--regenerate-experts"}
_SWEPT = _ANY | {"--seeds", "--episodes", "--final-window", "--settings", "--results-dir",
                 "--figures-dir"}
READS = {
    "figure3": _SWEPT | {"--methods"},
    "quick": _SWEPT | {"--quick", "--methods"},
    "sensitivity": _SWEPT | {"--sensitivity", "--choices"},
    "targets": _SWEPT | {"--targets"},
    "regime": _SWEPT | {"--regime"},
    "weights": _SWEPT | {"--weights"},
    "animations": _ANY | {"--animations", "--episodes", "--settings", "--figures-dir"},
    "experts-only": _ANY | {"--experts-only", "--settings", "--results-dir"},  # the lock's
}
"""The options each job reads (`--experts-only` is a job of its own); any other is refused."""
RUNS_PER_SEED = {
    "figure3": lambda settings, kinds: len(settings) * len(kinds),
    "quick": lambda settings, kinds: len(settings) * len(kinds),
    "sensitivity": lambda settings, kinds: studies.sensitivity_runs_per_seed(settings, kinds),
    "targets": lambda settings, kinds: studies.targets_runs_per_seed(settings),
    "regime": lambda settings, kinds: regime.runs_per_seed(regime.cells_for(settings)),
    "weights": lambda settings, kinds: weights.runs_per_seed(regime.cells_for(settings)),
    "animations": lambda settings, kinds: len(settings) * len(runs.METHODS),  # seeds: 1
}
"""How many runs a job holds per seed, for prepare.check_size (at most)."""


def folder(text):
    """A folder option's value: a Path, never the empty string (the working directory)."""
    if not text:
        raise argparse.ArgumentTypeError(f"must name a folder, got {text!r}")
    return Path(text)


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
    job.add_argument("--weights", action="store_true",
                     help="the weights study: target (mixture, barycenter) x expert weights (by "
                     "length, equal) on the regime map's cells whose demonstrations differ in "
                     "length, and the ideal expert trained on the agent's dynamics")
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
    p.add_argument("--results-dir", type=folder, default=None,
                   help="where runs and summaries go (default: a folder of results/ named "
                   "for the job; docs/SWEEP.md)")
    p.add_argument("--figures-dir", type=folder, default=None,
                   help="where the figures go (default: figures/ for the full default jobs, "
                   "else the results dir)")
    p.add_argument("--regenerate-experts", action="store_true",
                   help="retrain the experts of --settings and overwrite data/experts_*.npz")
    p.add_argument("--experts-only", action="store_true",
                   help="stop after loading (or retraining) the experts; prints their table")
    return p


def chosen_window(window, episodes):
    """`--final-window` when it differs from the default for `episodes`, else None."""
    return None if window in (None, min(runs.ExperimentConfig.final_window, episodes)) else window


def full_default(job, seeds, episodes, settings, kinds, window=None):
    """True for the jobs whose output is committed in figures/ (the full reproduction,
    sensitivity study, targets study and animations) and for `--quick` with every option
    at its default; `window`: the final window, None or its default for the run length."""
    if chosen_window(window, episodes) is not None:
        return False
    defaults = {
        "quick": (QUICK["seeds"], QUICK["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "figure3": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "targets": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "regime": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "weights": (FULL["seeds"], FULL["episodes"], list(experts.SETTINGS), list(runs.RUN_KINDS)),
        "sensitivity": (studies.SENSITIVITY_SEEDS, FULL["episodes"], list(experts.SETTINGS),
                        list(studies.SENSITIVITY)),
        "animations": (seeds, FULL["episodes"], list(studies.ANIMATED), list(kinds)),
    }
    return defaults.get(job) == (seeds, episodes, list(settings), list(kinds))


def paths(job, seeds, episodes, settings, kinds, results_dir=None, figures_dir=None,
          window=None):
    """Where a job writes: (results_dir, figures_dir), as docs/SWEEP.md's table says; a
    custom job's folder is named by a digest of its options, so that rerunning the same
    command finds and resumes it."""
    default = full_default(job, seeds, episodes, settings, kinds, window)
    full = default and job != "quick"
    if results_dir is None:
        if default:
            results_dir = prepare.RESULTS_DIR / ("full" if full else "quick")
        else:
            on_figure3 = ("quick", "targets", "regime", "weights")  # jobs on Figure 3's runs
            job_key = "figure3" if job in on_figure3 else job
            key = [job_key, seeds, episodes, list(settings), list(kinds)]
            if chosen_window(window, episodes) is not None:
                key.append(window)
            key = json.dumps(key)
            results_dir = prepare.RESULTS_DIR / f"custom-{hashlib.sha256(key.encode()).hexdigest()[:8]}"
    if figures_dir is None:
        figures_dir = prepare.FIGURES_DIR if full else results_dir
    return Path(results_dir), Path(figures_dir)


def job_of(p, args, argv):
    """The job the options name; a usage error for an option given twice or one that the
    job does not read (READS), naming the option and the job."""
    argv = sys.argv[1:] if argv is None else list(argv)
    job = "experts-only" if args.experts_only else next(
        (j for j in JOBS[1:] if getattr(args, j)), "figure3")
    name = {j: f"--{j}" for j in READS} | {"figure3": "the Figure 3 reproduction"}
    for option in sorted(set().union(*READS.values())):
        n = sum(a == option or a.startswith(option + "=") for a in argv)
        if n > 1:
            p.error(f"{option} is given {n} times; give it once")
        if n and option not in READS[job]:
            readers = ", ".join(name[j] for j in READS if option in READS[j])
            p.error(f"{option} is not read by {name[job]}; leave it out (read by {readers})")
    return job


def run(argv=None):
    """Parse `argv`, check everything, then do the job. Returns the exit status."""
    p = parser()
    args = p.parse_args(argv)
    job = job_of(p, args, argv)
    try:
        return _run(args, job)
    except (RuntimeError, ValueError, TypeError) as err:
        if sweep.stopping():  # an error the stop caused (inside an import, say): the stop's line
            raise
        if isinstance(err, RuntimeError):  # a busy folder, a file not written, failed runs
            print(err, file=sys.stderr)
            return 1
        p.error(str(err))  # bad option values or data: a usage error


def _run(args, job):
    preset = QUICK if job == "quick" else FULL
    seeds = args.seeds
    if seeds is None:
        seeds = studies.SENSITIVITY_SEEDS if job == "sensitivity" else preset["seeds"]
    episodes = preset["episodes"] if args.episodes is None else args.episodes
    episodes = sweep.check_int("--episodes", episodes, 1)
    seeds = sweep.check_int("--seeds", seeds, 1)
    workers = sweep.check_int("--workers", args.workers, 1)
    if args.final_window is not None:
        sweep.check_int("--final-window", args.final_window, 1)
    config = prepare.sweep_config(None, episodes, args.final_window)  # the library's rule
    settings = sweep.check_names("--settings", args.settings, experts.SETTINGS)
    if job == "animations" and settings == list(experts.SETTINGS):
        settings = list(studies.ANIMATED)
    kinds = (sweep.check_names("--choices", args.choices, studies.SENSITIVITY)
             if job == "sensitivity" else sweep.check_names("--methods", args.methods, runs.RUN_KINDS))
    if job in RUNS_PER_SEED:  # every check before the disk is touched
        prepare.check_size(RUNS_PER_SEED[job](settings, kinds), 1 if job == "animations" else seeds,
                           config,  # the options that set its size:
                           "--episodes" if job == "animations" else "--seeds and --episodes")
    results_dir, figures_dir = paths(job, seeds, episodes, settings, kinds, args.results_dir,
                                     args.figures_dir, args.final_window)
    writes = {"--results-dir": results_dir, "--figures-dir": figures_dir}
    if job in ("animations", "experts-only"):  # one folder: the figures, or the lock
        writes.pop("--results-dir" if job == "animations" else "--figures-dir")
    folders = [sweep.check_writable(option, path) for option, path in writes.items()]
    results_dir, figures_dir = Path(results_dir), Path(figures_dir)
    start = time.perf_counter()
    with contextlib.ExitStack() as held:
        for path in folders:
            held.enter_context(sweep.lock(path))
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
        plan = prepare.Sweep(seeds=seeds, workers=workers, results_dir=results_dir,
                             figures_dir=figures_dir, config=config, expert_sets=expert_sets)
        if job == "animations":
            studies.make_animations(figures_dir, settings, config=config, expert_sets=expert_sets)
            print(f"done in {time.perf_counter() - start:.0f}s; animations: {figures_dir}")
            return 0
        if job == "sensitivity":
            result = studies.run_sensitivity(settings, kinds, plan)
            table, name = stats.format_sensitivity(result), "sensitivity.json"
        elif job == "targets":
            result = studies.run_targets(settings, plan)
            table, name = studies.format_targets(result), "targets.json"
        elif job == "regime":
            result = regime.run_regime(regime.cells_for(settings), plan)
            table, name = regime.format_regime(result), "regime.json"
        elif job == "weights":
            result = weights.run_weights(regime.cells_for(settings), plan)
            table, name = weights.format_weights(result), "weights.json"
        else:
            result = figure3.run_experiment(settings, kinds, plan)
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
    status = main()
    if sweep.stopping():  # skip the interpreter's finalization, in which a C extension whose
        sys.stdout.flush()  # import the stop broke may crash; every file is already whole
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)
