"""Studies beyond Figure 3: the open choices changed one by one, where the agents end up,
and animations of the experts and agents.

    SENSITIVITY, run_sensitivity   -- SMMOTIL − SCOTIL with each open choice changed alone
    target_distances, run_targets  -- nearer the experts' mixture (SCOTIL's target) or their
                                      barycenter (SMMOTIL's)? plus the four-expert ablation
    sensitivity_runs_per_seed,     -- the runs each study holds per seed (its memory check)
    targets_runs_per_seed
    make_animations                -- GIFs of the experts and of trained agents

Each study goes through runs.make_task and sweep.run_tasks, so its runs are saved,
resumed and reused exactly like Figure 3's (the default cells reuse the full runs).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

import dqn_numpy
import envs
import smmotil
from experiment import experts, figures, prepare, runs, stats, sweep


@dataclasses.dataclass(frozen=True)
class Choice:
    """One cell row of the sensitivity study."""

    changes: dict
    """ExperimentConfig fields changed from the default."""
    means: str
    """What the change means, in words."""
    envs: tuple = ("Pendulum", "CartPole")
    """The environments it applies to."""
    score: str = "return"
    """The per-episode array whose final-window mean is compared."""


SENSITIVITY = {
    "default": Choice({}, "every default: β = 1, α·exp(−β·n·c), agent part, Pendulum-v0, "
                          "subsample, K = 50; true return"),
    "beta=0.2": Choice({"reward_beta": 0.2}, "reward sharpness β = 0.2"),
    "beta=5": Choice({"reward_beta": 5.0}, "reward sharpness β = 5"),
    "negative cost": Choice({"reward_transform": "negative"}, "reward −n·c, the literal cost"),
    "full tuple": Choice({"smmotil_part": "tuple"}, "SMMOTIL rewarded by the full-tuple cost"),
    "Pendulum-v1": Choice({"pendulum_version": "v1"}, "the agent on Pendulum-v1 (experts stay "
                          "v0)", envs=("Pendulum",)),
    "exact pool": Choice({"scotil_exact_pool": True}, "SCOTIL matches the whole pool"),
    "K=5": Choice({"n_directions": 5}, "K = 5 directions instead of 50"),
    "imitation reward": Choice({}, "the default runs compared on the imitation reward each "
                               "agent is trained on (the paper's 'mean rewards' read "
                               "literally)", score="imitation_return"),
}
"""The sensitivity study: name -> Choice."""
SENSITIVITY_SEEDS = 6
"""Seeds per cell of the sensitivity study."""


def sensitivity_runs_per_seed(settings, choices):
    """Runs the sensitivity study holds per seed, at most (a choice skips the panels of the
    other environment): both methods with every choice on every panel."""
    return len(settings) * len(choices) * len(runs.METHODS)


def run_sensitivity(settings=tuple(experts.SETTINGS), choices=tuple(SENSITIVITY),
                    sweep_args=None):
    """SMMOTIL − SCOTIL of the final score with each Choice applied alone to the config of
    `sweep_args` (a prepare.Sweep; None: Sweep(), SENSITIVITY_SEEDS seeds).

    Per (panel, choice) cell: stats.study_cell (bootstrap interval and p-value, verdict),
    and over the table Holm's correction and the number of cells that chance alone would
    make significant. Writes ``sensitivity.json`` to results_dir and figures_dir (default:
    results_dir) and ``sensitivity.png``. Returns that dict.
    """
    settings = sweep.check_names("settings", settings, experts.SETTINGS)
    choices = sweep.check_names("choices", choices, SENSITIVITY)
    per_seed = sensitivity_runs_per_seed(settings, choices)
    with prepare.prepared(settings, sweep_args, runs_per_seed=per_seed,
                          seeds=SENSITIVITY_SEEDS) as sw:
        seeds, base, expert_sets = sw.seeds, sw.config, sw.expert_sets
        start = time.perf_counter()
        cells_of = [(c, g) for c in choices for g in settings
                    if experts.SETTINGS[g][0] in SENSITIVITY[c].envs]
        tasks = {}
        for c, g in cells_of:
            cfg = dataclasses.replace(base, **SENSITIVITY[c].changes)
            for m in runs.METHODS:
                for s in seeds:
                    tasks[c, g, m, s] = runs.make_task(g, m, s, cfg, expert_sets[g])
        results, computed = sw.run_all(tasks)
        rng = np.random.default_rng(np.random.SeedSequence([len(seeds), base.bootstrap_samples]))
        cells = {g: {} for g in settings}
        for g in settings:
            for c in choices:
                if (c, g) not in cells_of:
                    continue
                key = SENSITIVITY[c].score
                score = {m: [runs.final_score(results[c, g, m, s], base, key) for s in seeds]
                         for m in runs.METHODS}
                cells[g][c] = stats.study_cell(score["scotil"], score["smmotil"], base, rng)
        n_cells, by_chance = stats.mark_holm(cells, 1.0 - base.confidence)
        study = {"choices": {c: SENSITIVITY[c].means for c in choices}, "seeds": seeds,
                 "config": sweep.canonical(dataclasses.asdict(base)), "cells": cells,
                 "n_cells": n_cells, "confidence": base.confidence,
                 "expected_by_chance": by_chance,
                 "code": sweep.code_digests(runs.code_files("smmotil"))}
        sw.write(study, "sensitivity.json", figures.plot_sensitivity, computed, start)
    return study


# ---------------------------------------------------------------------------------------
# Targets: the experts' mixture (SCOTIL) and their barycenter (SMMOTIL), and the agents
# ---------------------------------------------------------------------------------------
TARGET_DRAWS = 10
"""Independent draws of K = 50 directions averaged in each sliced W2² of the study."""
DEGENERATE = ("cartpole-mass", 0)
"""The expert left out by the ablation: cartpole-mass's masscart = 0.001 kg expert, whose
demonstration has 2 states."""


def without_expert(expert_set, index):
    """`expert_set` (an ExpertSet) without its expert `index`: the others' demonstrations and
    meta, in order (the targets study's and the regime map's four-expert ablation)."""
    keep = [i for i in range(len(expert_set.states)) if i != index]
    return experts.ExpertSet(expert_set.setting, tuple(expert_set.states[i] for i in keep),
                             tuple(expert_set.meta[i] for i in keep))


def target_distances(states, demonstrations, rng, draws=TARGET_DRAWS, K=50):
    """Sliced W2² (standardised by the pooled demonstrations, K directions, mean of `draws`
    draws) from the states `states` (n, d) to the experts' mixture (the pooled
    demonstrations) and to their barycenter (smmotil.barycenter_w2_costs, equal weights).

    Returns {"mixture": float, "barycenter": float}.

    >>> rng = np.random.default_rng(0)
    >>> demos = [rng.normal(size=(50, 2)) for _ in range(3)]
    >>> d = target_distances(np.concatenate(demos), demos, rng)
    >>> d["mixture"] < 1e-12
    True
    """
    scale = smmotil.Standardizer.fit(demonstrations)
    x = scale.transform(states)
    demos = [scale.transform(e) for e in demonstrations]
    pool = np.concatenate(demos)
    mixture, barycenter = [], []
    for _ in range(draws):
        theta = smmotil.sample_directions(K, x.shape[1], rng)
        mixture.append(smmotil.sliced_w2_squared(x, pool, theta))
        barycenter.append(np.sum(smmotil.barycenter_w2_costs(x, demos, theta)))
    return {"mixture": float(np.mean(mixture)), "barycenter": float(np.mean(barycenter))}


def _nearness_verdict(test):
    """Words for (d_bary − d_mix) of SMMOTIL minus that of SCOTIL: below 0 means SMMOTIL's
    agents end relatively nearer the barycenter, as the paper's mechanism says they should."""
    if test["ci_high"] < 0:
        return "SMMOTIL nearer the barycenter than SCOTIL (mechanism holds)"
    if test["ci_low"] > 0:
        return "SCOTIL nearer the barycenter than SMMOTIL (mechanism reversed)"
    return "no significant difference (mechanism not supported)"


def targets_runs_per_seed(settings):
    """Runs the targets study holds per seed, at most: both methods on every panel and on
    the ablation."""
    return (len(settings) + 1) * len(runs.METHODS)


def run_targets(settings=tuple(experts.SETTINGS), sweep_args=None):
    """Where each imitating agent ends: per panel, the mixture–barycenter distance; per run,
    the final agent's greedy states (saved with the run) to the mixture and to the
    barycenter; per method, the mean and bootstrap interval of d(bary) − d(mix) over seeds
    and the nearness verdict. Then the ablation: cartpole-mass without its degenerate
    expert, both methods, and its Figure 3 verdict. `sweep_args` is a prepare.Sweep (None:
    Sweep(), 10 seeds); saved runs are reused (the runs of the full reproduction, by
    default). Writes ``targets.json`` and ``targets.png``."""
    settings = sweep.check_names("settings", settings, experts.SETTINGS)
    with prepare.prepared(settings, sweep_args,
                          runs_per_seed=targets_runs_per_seed(settings)) as sw:
        seeds, config, expert_sets = sw.seeds, sw.config, sw.expert_sets
        start = time.perf_counter()
        panels = dict(expert_sets)
        ablate, left_out = DEGENERATE
        if ablate in settings:
            panels[ablate + "-4experts"] = without_expert(expert_sets[ablate], left_out)
        tasks = {}
        for name, expert_set in panels.items():
            for m in runs.METHODS:
                for s in seeds:
                    tasks[name, m, s] = runs.make_task(expert_set.setting, m, s, config,
                                                       expert_set, name=name)
        results, computed = sw.run_all(tasks)
        rng = np.random.default_rng(np.random.SeedSequence([len(seeds), 20]))
        out = {"seeds": seeds, "draws": TARGET_DRAWS, "greedy_seeds": list(runs.GREEDY_SEEDS),
               "panels": {}, "code": sweep.code_digests(runs.code_files("smmotil"))}
        for name, expert_set in panels.items():
            demos = list(expert_set.states)
            entry = {"experts": len(demos),
                     "mixture_to_barycenter": target_distances(np.concatenate(demos), demos,
                                                               rng)["barycenter"],
                     "experts_to_mixture": [target_distances(e, demos, rng)["mixture"]
                                            for e in demos],
                     "runs": {}}
            delta = {}
            for m in runs.METHODS:
                d = [target_distances(results[name, m, s]["greedy_states"], demos, rng)
                     for s in seeds]
                delta[m] = np.array([x["barycenter"] - x["mixture"] for x in d])
                mean = stats.bootstrap_mean(delta[m], config.bootstrap_samples,
                                            config.confidence, rng)
                entry["runs"][m] = {"to_mixture": [x["mixture"] for x in d],
                                    "to_barycenter": [x["barycenter"] for x in d],
                                    "bary_minus_mix_mean": mean["mean"],
                                    "ci_low": mean["ci_low"], "ci_high": mean["ci_high"]}
            test = stats.bootstrap_difference(delta["smmotil"], delta["scotil"],
                                              config.bootstrap_samples, config.confidence, rng)
            test["verdict"] = _nearness_verdict(test)
            entry["smmotil_minus_scotil_bary_minus_mix"] = test
            final = {m: [runs.final_score(results[name, m, s], config) for s in seeds]
                     for m in runs.METHODS}
            score = stats.bootstrap_difference(final["smmotil"], final["scotil"],
                                               config.bootstrap_samples, config.confidence, rng)
            score["verdict"] = stats.claim_verdict(score)
            entry["final_score_smmotil_minus_scotil"] = score
            out["panels"][name] = entry
        sw.write(out, "targets.json", figures.plot_targets, computed, start)
    return out


def format_targets(study):
    """The targets study as plain text: one block per panel."""
    lines = []
    for name, e in study["panels"].items():
        t, f = e["smmotil_minus_scotil_bary_minus_mix"], e["final_score_smmotil_minus_scotil"]
        lines.append(f"{name} ({e['experts']} experts): mixture–barycenter SW2² "
                     f"{e['mixture_to_barycenter']:.3f}; experts to mixture "
                     f"{np.median(e['experts_to_mixture']):.3f} (median)")
        for m, r in e["runs"].items():
            lines.append(f"  {m:8s} agent to mixture {np.mean(r['to_mixture']):.3f}, to "
                         f"barycenter {np.mean(r['to_barycenter']):.3f}; d(bary) − d(mix) "
                         f"{r['bary_minus_mix_mean']:+.3f} [{r['ci_low']:+.3f}, {r['ci_high']:+.3f}]")
        lines.append(f"  SMMOTIL − SCOTIL of d(bary) − d(mix): {t['difference']:+.3f} "
                     f"[{t['ci_low']:+.3f}, {t['ci_high']:+.3f}] -> {t['verdict']}")
        lines.append(f"  final score SMMOTIL − SCOTIL: {f['difference']:+.1f} "
                     f"[{f['ci_low']:+.1f}, {f['ci_high']:+.1f}] -> {f['verdict']}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Animations
# ---------------------------------------------------------------------------------------
ANIMATED = ("pendulum-length", "cartpole-length")
"""The panels whose experts and trained agents are animated."""


def make_animations(figures_dir=prepare.FIGURES_DIR, settings=ANIMATED, seed=0, config=None,
                    progress=print, expert_sets=None):
    """GIFs of the five experts of each panel, of a trained SCOTIL and SMMOTIL agent, and of
    one expert beside the two imitators.

    The agents are trained with runs.imitate (seed `seed`, the full config) and then run
    greedily from the same start state on the agent's dynamics. Writes
    ``experts_<setting>.gif``, ``agents_<setting>.gif`` and ``imitation_<setting>.gif`` (the
    expert of Table 1 nearest the agent's parameter, beside both agents); returns
    {path: n_frames}. `expert_sets` (setting -> ExpertSet), when the caller has loaded them
    already; default: the cached demonstrations.
    """
    from experiment import animations

    config = runs.ExperimentConfig() if config is None else config
    written = {}
    for setting in sweep.check_names("settings", list(settings), experts.SETTINGS):
        env_name, key = experts.SETTINGS[setting]
        expert_set = (experts.load_experts(setting) if expert_sets is None
                      else expert_sets[setting])
        lengths = [m["params"]["length"] for m in expert_set.meta]
        names = [f"{key} = {m['params'][key]}" for m in expert_set.meta]
        path = Path(figures_dir) / f"experts_{setting}.gif"
        written[path] = animations.animate(list(expert_set.states), env_name, lengths, names, path)
        params = runs.run_spec(setting, runs.METHODS[0], seed, config, expert_set)["params"]
        env = envs.make(env_name, **params)                  # the agent's dynamics
        trajectories = []
        for method in runs.METHODS:
            _, agent = runs.imitate(method, setting, seed, config, expert_set)
            states, ret = dqn_numpy.rollout(env, agent.greedy_action, seed=config.episodes)
            trajectories.append(states)
            progress(f"{setting} {method}: trained, greedy return {ret:.1f}")
        titles = [f"SCOTIL agent, {key} = {params[key]}", f"SMMOTIL agent, {key} = {params[key]}"]
        path = Path(figures_dir) / f"agents_{setting}.gif"
        written[path] = animations.animate(trajectories, env_name, [params["length"]] * 2,
                                           titles, path)
        near = min(range(len(names)), key=lambda i: abs(math.log(
            expert_set.meta[i]["params"][key] / params[key])))  # nearest in log scale
        path = Path(figures_dir) / f"imitation_{setting}.gif"
        written[path] = animations.animate(
            [expert_set.states[near], *trajectories], env_name,
            [lengths[near], params["length"], params["length"]],
            [f"expert, {names[near]}", *titles], path)
        progress(f"wrote {path} and the experts' and agents' GIFs")
    return written
