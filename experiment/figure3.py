"""Figure 3 of the paper [1]: every panel, method and seed, then the summary, then the figure.

`run_experiment` is the whole reproduction, read top-down: one task per (panel, method,
seed) from runs.make_task, all run by sweep.run_tasks (saved, resumed, reused), then
stats.summarize and figures.plot_figure3. The seeds, episodes, pool, folders and config
come in one prepare.Sweep, set up by prepare.prepared as every study's.

Paper map (section -> function)
    Sec. 4, Table 1: experts and their demonstrations -> experts.ensure_experts
    Figure 3: 4 panels x 10 seeds, mean +- std          -> run_experiment, figures.plot_figure3
    "SMMOTIL's mean rewards are constantly higher"     -> stats.summarize (bootstrap interval)
"""

from __future__ import annotations

import dataclasses
import time

from experiment import experts, figures, prepare, runs, stats, sweep

ANNOUNCE_RUNS = 10_000
"""From this many runs on, a line says that the runs are being described before the first
progress line (about a millisecond each)."""


def run_experiment(settings=tuple(experts.SETTINGS), methods=runs.RUN_KINDS, sweep_args=None):
    """Run the reproduction of Figure 3 and summarise it.

    `sweep_args` is a prepare.Sweep (None: Sweep(), 10 seeds). Every run is a pure function
    of its `runs.run_spec`, computed on its executor (any Executor; default: a process pool
    of its workers) and saved to its results_dir as it arrives; a run saved from the same
    spec and the same code is reused (docs/SWEEP.md). One sweep at a time may use a results
    dir or a figures dir. ``summary.json`` goes to results_dir and figures_dir (default:
    results_dir), with the PNGs of Figure 3. Its episodes shorten the default windows as
    prepare.sweep_config says.

    Returns the summary dict (stats.summarize, plus the config, the code digests, the
    failures and the wall time). Raises RuntimeError, after every other run is saved, when
    some runs crashed; sweep.SaveFailed at the first file that cannot be written;
    sweep.Interrupted on Ctrl-C or SIGTERM.
    """
    settings = sweep.check_names("settings", settings, experts.SETTINGS)
    methods = sweep.check_names("methods", methods, runs.RUN_KINDS)
    with prepare.prepared(settings, sweep_args, any(m in runs.METHODS for m in methods),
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
        results, failures, computed = sw.run_some(tasks)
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
        sw.write(summary, "summary.json", figures.plot_figure3, computed, start)
    if failures:
        raise RuntimeError("runs failed (group, method, seed, error): "
                           + "; ".join(map(str, failures)))
    return summary
