"""The weights study: where SCOTIL beats SMMOTIL, is it the geometry or the experts' weights?

SCOTIL's target is the experts' mixture with each expert weighed by the length of its
demonstration (concatenating, paper Sec. 3.1); SMMOTIL's is their barycenter with the equal
weights 1/P (Eq. 6). Where one demonstration is short (a failing expert) the two methods
differ in both. This study crosses target {mixture, barycenter} with weights {by length,
equal} (smmotil's ``expert_weights``) on every Figure 3 panel and regime-map cell whose
demonstrations differ in length; where all lengths are equal the two weightings give the
same target and the cell is left out. It also measures the premise of the paper on the
ideal expert: an expert trained on the agent's own dynamics (experts.ensure_ideal).

    TARGETS, PAIRS              -- the four (method, weights) targets; the pairs sharing a factor
    projected, sw2              -- a target or a set of states on K directions; SW2² of two
    target_distances            -- states to each of the four targets (standardised SW2²)
    states_distance             -- states to other states (a final agent to the ideal expert)
    separations                 -- SW2² of every pair of targets, before any training
    cells_of, runs_per_seed     -- the cells whose lengths differ; the runs they hold per seed
    run_weights, format_weights -- the study: weights.json and weights.png

The paper's two targets (SCOTIL by length, SMMOTIL equal) are Figure 3's and the regime
map's runs exactly (the same specs in the same results dir), so they are reused. SCOTIL's
equal-weight measure is drawn with replacement (smmotil.concatenate_and_subsample), the
paper's by length without; the distances below are to the exact targets.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

import smmotil
from experiment import experts, figures, prepare, regime, runs, stats, studies, sweep

TARGETS = {"mixture, by length": ("scotil", "length"), "mixture, equal": ("scotil", "equal"),
           "barycenter, by length": ("smmotil", "length"),
           "barycenter, equal": ("smmotil", "equal")}
"""The four targets: name -> (the method that matches it, its expert weights); the paper's
are "mixture, by length" (SCOTIL) and "barycenter, equal" (SMMOTIL)."""
PAIRS = {"weights, on the mixture": ("mixture, by length", "mixture, equal"),
         "weights, on the barycenter": ("barycenter, by length", "barycenter, equal"),
         "geometry, by length": ("mixture, by length", "barycenter, by length"),
         "geometry, equal": ("mixture, equal", "barycenter, equal")}
"""The pairs of targets sharing a factor: name -> (a, b); each reports b − a (equal − by
length for the weights, barycenter − mixture for the geometry)."""
STUDY_SEED = 33
"""Seed (with the number of seeds) of the study's directions and bootstrap resamples."""


# ---------------------------------------------------------------------------------------
# The four targets on K directions, and SW2² between any two measures
# ---------------------------------------------------------------------------------------
def projected(target, demonstrations, theta):
    """A target of TARGETS projected on the directions `theta` (K, d), as a weighted 1D
    measure per direction: (values (K, n), weights (n,)).

    The mixture's atoms are the pooled states, of mass 1/Σ_q T_q by length and 1/(P·T_p)
    equal (a state of expert p). The barycenter's are, per direction, the 1D W2 barycenter
    of the projected experts: its quantile function is Σ_p λ_p F⁻¹_p (λ_p = T_p/Σ_q T_q by
    length, 1/P equal), constant on the segments between the merged levels i/T_p, of mass
    their width; the atom of expert p on a segment is its sorted state covering it.
    """
    _, by = TARGETS[sweep.check_choice("target", target, TARGETS)]
    demos = [np.asarray(e, dtype=np.float64) for e in demonstrations]
    lengths = np.array([len(e) for e in demos])                          # (P,) T_p
    lam = lengths / lengths.sum() if by == "length" else np.full(len(demos), 1 / len(demos))
    if target.startswith("mixture"):
        mass = np.repeat(lam / lengths, lengths)                         # (Σ T_p,) λ_p/T_p
        return theta @ np.concatenate(demos).T, mass
    levels = np.unique(np.concatenate([np.arange(1, t + 1) / t for t in lengths]))  # (L,)
    mass = np.diff(levels, prepend=0.0)                                  # segment widths
    middle = levels - mass / 2
    values = sum(w * np.sort(theta @ e.T, axis=1)[:, np.minimum((middle * t).astype(int), t - 1)]
                 for w, e, t in zip(lam, demos, lengths))                # (K, L) Σ_p λ_p F⁻¹_p
    return values, mass


def sw2(first, second):
    """Monte Carlo SW2² of two projected measures ((K, n) values, (n,) weights or None for
    uniform): the mean over the K directions of the 1D W2² (smmotil.w2_1d_costs)."""
    (x, a), (y, b) = first, second
    return float(np.mean(smmotil.w2_1d_costs(x, y, a, b).sum(axis=1)))


def _standardised(demonstrations, *states):
    """The demonstrations, and each of `states`, standardised by the pooled demonstrations
    (smmotil.Standardizer, as the rewards see them)."""
    scale = smmotil.Standardizer.fit(demonstrations)
    return [scale.transform(e) for e in demonstrations], [scale.transform(s) for s in states]


def target_distances(states, demonstrations, rng, draws=studies.TARGET_DRAWS, K=50):
    """Standardised SW2² from the states `states` (n, d) to each of the four TARGETS, each
    the mean of `draws` draws of K directions (the same directions for the four): as
    studies.target_distances, which gives the paper's two. Returns {target: float}."""
    demos, (x,) = _standardised(demonstrations, states)
    out = {t: [] for t in TARGETS}
    for _ in range(draws):
        theta = smmotil.sample_directions(K, x.shape[1], rng)
        for t in TARGETS:
            out[t].append(sw2((theta @ x.T, None), projected(t, demos, theta)))
    return {t: float(np.mean(v)) for t, v in out.items()}


def states_distance(states, others, demonstrations, rng, draws=studies.TARGET_DRAWS, K=50):
    """Standardised SW2² (by the pooled `demonstrations`, as target_distances) from the
    states `states` to the states `others` (e.g. a final agent's to the ideal expert's),
    the mean of `draws` draws of K directions (smmotil.sliced_w2_squared)."""
    _, (x, y) = _standardised(demonstrations, states, others)
    return float(np.mean([smmotil.sliced_w2_squared(x, y, smmotil.sample_directions(
        K, x.shape[1], rng)) for _ in range(draws)]))


def separations(demonstrations, draws=studies.TARGET_DRAWS, K=50):
    """Standardised SW2² of every pair of the four TARGETS ("a | b": float), the mean of
    `draws` draws of K directions seeded by regime.SEPARATION_SEED: "mixture, by length |
    barycenter, equal" is the regime map's separation."""
    demos, _ = _standardised(demonstrations)
    rng = np.random.default_rng(regime.SEPARATION_SEED)
    names = list(TARGETS)
    out = {f"{a} | {b}": [] for i, a in enumerate(names) for b in names[i + 1:]}
    for _ in range(draws):
        theta = smmotil.sample_directions(K, demos[0].shape[1], rng)
        measure = {t: projected(t, demos, theta) for t in names}
        for pair in out:
            a, b = pair.split(" | ")
            out[pair].append(sw2(measure[a], measure[b]))
    return {pair: float(np.mean(v)) for pair, v in out.items()}


# ---------------------------------------------------------------------------------------
# The study
# ---------------------------------------------------------------------------------------
def cells_of(cells, demos):
    """The cells of `cells` whose demonstrations (`demos`: cell name -> ExpertSet) differ in
    length, in order, and the names of those left out (all lengths equal)."""
    kept = [c for c in cells if len({len(x) for x in demos[c.name].states}) > 1]
    return kept, [c.name for c in cells if c not in kept]


def runs_per_seed(cells):
    """Runs the study holds per seed, at most: the four targets' runs in every cell."""
    return len(cells) * len(TARGETS)


def _summary(values, config, rng):
    return {"per_seed": list(values), **stats.bootstrap_mean(
        values, config.bootstrap_samples, config.confidence, rng)}


def _pair_verdict(test, a, b):
    """Words for b − a of the final score, from its interval."""
    if test["ci_low"] > 0:
        return f"{b} above {a}"
    if test["ci_high"] < 0:
        return f"{a} above {b}"
    return "no significant difference"


def _demonstrations(cells, sw, spread_sets, ideal_sets):
    """Each cell's demonstrations {name: ExpertSet} (regime.cell_experts, from the checked
    Sweep `sw`'s Table 1 sets and `spread_sets`, None: loaded or trained) and the ideal
    experts of the cells' envs (`ideal_sets`, None: experts.ensure_ideal)."""
    env_names = list(dict.fromkeys(experts.SETTINGS[c.setting][0] for c in cells))
    if spread_sets is None:
        spread_sets = regime.spread_sets_for(cells, sw.executor, sw.workers, sw.progress)
    if ideal_sets is None:
        ideal_sets = experts.ensure_ideal(env_names, sw.executor, sw.workers,
                                          progress=sw.progress)
    missing = sorted(set(env_names) - set(ideal_sets))
    if missing:
        raise ValueError(f"ideal_sets has no ideal expert for {missing}")
    return ({c.name: regime.cell_experts(c, sw.expert_sets, spread_sets) for c in cells},
            ideal_sets)


def run_weights(cells=regime.CELLS, sweep_args=None, spread_sets=None, ideal_sets=None):
    """The 2 × 2 of target × weights: per cell whose demonstrations differ in length, the
    final score of each target's runs over the seeds; for each pair of PAIRS, b − a of it
    with its bootstrap interval and p-value (stats.bootstrap_difference), Holm's correction
    across the study; the separations of the four targets (no run); every final agent's
    standardised SW2² to each target (target_distances of its greedy states); and the ideal
    expert's states to each target, and every final agent to the ideal expert's states.

    `cells` is a list of regime.Cells (default: the regime map's, which hold Figure 3's
    panels); `sweep_args` a prepare.Sweep (None: Sweep(), 10 seeds, results/full, whose
    saved runs are reused); `spread_sets` as in regime.run_regime; `ideal_sets` dict env
    name -> ExpertSet (default: experts.ensure_ideal, training the missing ones). Writes
    ``weights.json`` to results_dir and figures_dir and ``weights.png`` (figures.plot_weights);
    returns that dict. Raises RuntimeError naming the runs that failed, after the others are
    saved, and writes nothing then.
    """
    if not isinstance(cells, (list, tuple)) or not cells or not all(
            isinstance(c, regime.Cell) for c in cells):
        raise TypeError(f"cells must be a non-empty list of regime.Cells, got {cells!r}")
    if len({c.name for c in cells}) != len(cells):
        raise ValueError(f"cells must be distinct, got {[c.name for c in cells]}")
    settings = sweep.check_names("settings", list(dict.fromkeys(c.setting for c in cells)),
                                 experts.SETTINGS)
    env_names = list(dict.fromkeys(experts.SETTINGS[g][0] for g in settings))
    with prepare.prepared(settings, sweep_args, runs_per_seed=runs_per_seed(cells)) as sw:
        start = time.perf_counter()
        demos, ideal_sets = _demonstrations(cells, sw, spread_sets, ideal_sets)
        seeds, config = sw.seeds, sw.config
        kept, left_out = cells_of(cells, demos)
        tasks = {}
        for c in kept:
            for t, (m, by) in TARGETS.items():
                cfg = dataclasses.replace(config, expert_weights=by)
                for s in seeds:
                    tasks[c.name, t, s] = runs.make_task(c.setting, m, s, cfg, demos[c.name],
                                                         name=c.name)
        results, computed = sw.run_all(tasks)
        rng = np.random.default_rng(np.random.SeedSequence([len(seeds), STUDY_SEED]))
        study = {"seeds": seeds, "draws": studies.TARGET_DRAWS,
                 "config": sweep.canonical(dataclasses.asdict(config)),
                 "targets": {t: {"method": m, "expert_weights": by}
                             for t, (m, by) in TARGETS.items()},
                 "pairs": {p: {"a": a, "b": b} for p, (a, b) in PAIRS.items()},
                 "left_out": left_out,
                 "ideal": {e: {"demo_lengths": [len(x) for x in ideal_sets[e].states],
                               "demo_returns": [m.get("demo_return") for m in ideal_sets[e].meta],
                               "eval_returns": [m.get("eval_return_mean")
                                                for m in ideal_sets[e].meta]}
                           for e in env_names},
                 "confidence": config.confidence,
                 "code": sweep.code_digests(runs.code_files("smmotil")), "cells": {}}
        for c in kept:
            states = list(demos[c.name].states)
            ideal = np.concatenate(ideal_sets[experts.SETTINGS[c.setting][0]].states)
            final = {t: [runs.final_score(results[c.name, t, s], config) for s in seeds]
                     for t in TARGETS}
            entry = {"setting": c.setting, "knob": c.knob, "spread": c.spread, "cut": c.cut,
                     "demo_lengths": [len(x) for x in states],
                     "expert_eval_returns": [m.get("eval_return_mean")
                                             for m in demos[c.name].meta],
                     "separations": separations(states),
                     "ideal_to_target": target_distances(ideal, states, rng),
                     "final": final, "pairs": {}, "to_target": {}, "to_ideal": {}}
            near = entry["ideal_to_target"]  # the premise: which geometry is nearer the ideal
            entry["nearer_the_ideal"] = {w: "barycenter" if near[f"barycenter, {w}"] < near[
                f"mixture, {w}"] else "mixture" for w in ("by length", "equal")}
            for p, (a, b) in PAIRS.items():
                test = stats.bootstrap_difference(final[b], final[a], config.bootstrap_samples,
                                                  config.confidence, rng)
                entry["pairs"][p] = {**test, "verdict": _pair_verdict(test, a, b)}
            for t in TARGETS:
                greedy = [results[c.name, t, s]["greedy_states"] for s in seeds]
                dist = [target_distances(x, states, rng) for x in greedy]
                entry["to_target"][t] = {u: _summary([d[u] for d in dist], config, rng)
                                         for u in TARGETS}
                entry["to_ideal"][t] = _summary(
                    [states_distance(x, ideal, states, rng) for x in greedy], config, rng)
            study["cells"][c.name] = entry
        pairs = {name: e["pairs"] for name, e in study["cells"].items()}  # Holm across the study
        study["n_tests"], study["expected_by_chance"] = stats.mark_holm(
            pairs, 1.0 - config.confidence)
        sw.write(study, "weights.json", figures.plot_weights, computed, start)
    return study


def format_weights(study):
    """The study as a Markdown table: one row per cell and pair of targets."""
    lines = ["| cell | demo lengths | pair | b − a [95 % CI] | Holm | SW2²(a, b) | "
             "ideal to a / b |", "|---|---|---|---|---|---:|---|"]
    for name, e in study["cells"].items():
        for p, t in e["pairs"].items():
            a, b = study["pairs"][p]["a"], study["pairs"][p]["b"]
            lines.append(
                f"| {name} | {e['demo_lengths']} | {p} | {t['difference']:+.1f} "
                f"[{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] | "
                f"{'yes' if t['holm_significant'] else 'no'} | "
                f"{e['separations'][f'{a} | {b}']:.3f} | {e['ideal_to_target'][a]:.3f} / "
                f"{e['ideal_to_target'][b]:.3f} |")
    lines.append(f"\n{study['n_tests']} pairs at {study['confidence']:.0%}: chance alone makes "
                 f"about {study['expected_by_chance']:.1f} of them significant. Left out "
                 f"(all lengths equal): {', '.join(study['left_out']) or 'none'}.")
    return "\n".join(lines)
