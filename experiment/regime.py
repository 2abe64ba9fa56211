"""The regime map: SMMOTIL − SCOTIL against how far apart the two methods' targets are.

SCOTIL's target is the experts' mixture (their pooled states), SMMOTIL's their barycenter
(paper Sec. 3.1, 3.2). On Table 1's panels the two nearly coincide, except on cartpole-mass,
whose 2-state expert pulls the barycenter away. Two knobs move them apart step by step, in
pendulum-length and cartpole-length (KNOB_SETTINGS), everything else as in Figure 3:

    cut_expert, farthest_expert  -- knob 1, a failing expert: one demonstration cut to k states
    spread_params                -- knob 2, spread dynamics: Table 1's log-spread times s
    spread_set, ensure_spread_experts  -- their experts, trained and cached as Table 1's
    separation                   -- x: SW2²(mixture, barycenter), standardised units
    Cell, CELLS, CHOSEN          -- the cells of the map, chosen by their measured separation
    cells_for, runs_per_seed     -- the cells on some panels; the runs they hold per seed
    run_regime, format_regime    -- y: SMMOTIL − SCOTIL of the final score per cell, and where
                                    the final agents end; writes regime.json and regime.png
                                    (figures.plot_regime; figures.plot_picture draws the
                                    picture of one cell's targets and agents)

Every run goes through runs.make_task and sweep.run_tasks, so it is saved, resumed and
reused like Figure 3's: the Table 1 cells are Figure 3's runs and the ablation the targets
study's (by default those of the full reproduction, results/full). `python -m
experiment.regime` prints every candidate cell's separation, which needs no run.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from pathlib import Path

import numpy as np

import envs
import smmotil
from experiment import experts, figures, prepare, runs, stats, studies, sweep

KNOB_SETTINGS = ("pendulum-length", "cartpole-length")
"""The panels both knobs turn: five 200-state demonstrations each, from experts that succeed."""


# ---------------------------------------------------------------------------------------
# Knob 1: a failing expert
# ---------------------------------------------------------------------------------------
CUT_LENGTHS = (200, 50, 20, 8, 2)
"""k: the cut expert keeps its first k states (200: the whole demonstration, Table 1)."""


def farthest_expert(setting):
    """Index of the Table 1 expert of `setting` whose parameter is farthest from the agent's
    in log scale: the one cut by knob 1, as cartpole-mass's failing expert (the 0.001 kg
    cart) is its panel's farthest, so that k = 2 is cartpole-mass's situation made in a
    panel whose other four experts are unchanged."""
    env_name, key = experts.SETTINGS[sweep.check_choice("setting", setting, experts.SETTINGS)]
    agent = envs.PAPER_EXPERTS[env_name]["agent"][key]
    values = [p[key] for p in experts.expert_params(setting)]
    return max(range(len(values)), key=lambda i: abs(math.log(values[i] / agent)))


def cut_expert(expert_set, index, k):
    """`expert_set` with demonstration `index` cut to its first `k` states (the others the
    same arrays); that expert's meta records ``"cut_to": k``."""
    if not isinstance(expert_set, experts.ExpertSet):
        raise TypeError(f"expert_set must be an ExpertSet, got {type(expert_set).__name__}")
    n = len(expert_set.states)
    index = sweep.check_int("index", index, 0)
    if index >= n:
        raise ValueError(f"index must be < {n} (the number of experts), got {index}")
    k = sweep.check_int("k", k, 1)
    if k > len(expert_set.states[index]):
        raise ValueError(f"k must be <= {len(expert_set.states[index])} (the length of "
                         f"demonstration {index}), got {k}")
    states = list(expert_set.states)
    meta = list(expert_set.meta)
    states[index] = states[index][:k]
    meta[index] = {**meta[index], "cut_to": k}
    return experts.ExpertSet(expert_set.setting, tuple(states), tuple(meta))


# ---------------------------------------------------------------------------------------
# Knob 2: spread dynamics
# ---------------------------------------------------------------------------------------
SPREADS = (2, 4)
"""s: the experts' log-distance to the agent's parameter is Table 1's times s (1: Table 1)."""


def spread_params(setting, s):
    """Constructor parameters of the five experts of `setting` at spread `s`: Table 1's
    varied value p_i becomes p_agent · (p_i / p_agent)^s, rounded to 3 significant digits
    (the other parameters are the agent's).

    >>> [p["length"] for p in spread_params("pendulum-length", 2)]
    [0.09, 0.25, 1.44, 2.25, 2.89]
    """
    env_name, key = experts.SETTINGS[sweep.check_choice("setting", setting, experts.SETTINGS)]
    if isinstance(s, bool) or not isinstance(s, numbers.Real) or not 0 < s < math.inf:
        raise ValueError(f"s must be a finite number > 0, got {s!r}")
    agent = envs.PAPER_EXPERTS[env_name]["agent"][key]
    return tuple({**p, key: float(f"{agent * (p[key] / agent) ** s:.3g}")}
                 for p in experts.expert_params(setting))


def spread_file(setting, s, data_dir=experts.DATA_DIR):
    """Path of the cached demonstrations of the spread-`s` experts of `setting`."""
    return Path(data_dir) / f"experts_{setting}-spread{s}.npz"


def spread_set(setting, s, data_dir=experts.DATA_DIR):
    """The experts.CachedSet of the spread-`s` experts of `setting` in `data_dir`."""
    return experts.CachedSet(setting, spread_params(setting, s), spread_file(setting, s, data_dir),
                             f"{setting} spread {s}", "delete it and run `python reproduce.py "
                             "--regime` to retrain it", {"spread": s}, timed=True)


def load_spread_experts(setting, s, data_dir=experts.DATA_DIR):
    """Read and check the cached spread-`s` experts of `setting` (experts.read_experts):
    FileNotFoundError when absent; ValueError naming the file when it is damaged or holds
    other parameters."""
    return spread_set(setting, s, data_dir).load()


def ensure_spread_experts(settings=KNOB_SETTINGS, spreads=SPREADS, executor=None,
                          workers=None, data_dir=experts.DATA_DIR, config=None,
                          progress=print):
    """Load the cached spread experts of every (setting, s), training the missing ones as
    Table 1's (experts.ensure_cached; `config`: an ExpertConfig, default Table 1's).

    Returns dict (setting, s) -> ExpertSet, by setting then s.
    """
    settings = sweep.check_names("settings", settings, experts.SETTINGS)
    wanted = {(g, s): spread_set(g, s, data_dir) for g in settings for s in spreads}
    wanted = {k: wanted[k] for k in sorted(wanted, key=lambda k: (settings.index(k[0]), k[1]))}
    return experts.ensure_cached(wanted, False, executor, workers, config, progress)


# ---------------------------------------------------------------------------------------
# The cells of the map and their separation
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Cell:
    """One cell of the map: a panel's experts, at spread `spread`, with the farthest expert's
    demonstration cut to its first `cut` states (None: whole)."""

    setting: str
    """The Figure 3 panel (key of experts.SETTINGS): the agent and the experts' environment."""
    spread: object = 1
    """s of spread_params (1: Table 1's experts; else those of ensure_spread_experts)."""
    cut: object = None
    """k of cut_expert, applied to the expert farthest_expert names; None: no cut."""
    ablation: bool = False
    """True: cartpole-mass without its failing expert (studies.DEGENERATE), nothing else."""

    def __post_init__(self):
        sweep.check_choice("setting", self.setting, experts.SETTINGS)
        spread_params(self.setting, self.spread)
        if self.cut is not None:
            sweep.check_int("cut", self.cut, 1)
        if self.ablation not in (False, True) or self.ablation and (
                (self.setting, self.spread, self.cut) != (studies.DEGENERATE[0], 1, None)):
            raise ValueError(f"ablation must be False, or True for {studies.DEGENERATE[0]!r} "
                             f"alone (no spread, no cut), got {self!r}")

    @property
    def knob(self):
        """Which knob is turned: "table 1", "ablation", "cut", "spread" or "spread + cut"."""
        if self.ablation:
            return "ablation"
        return {(False, False): "table 1", (False, True): "cut", (True, False): "spread",
                (True, True): "spread + cut"}[self.spread != 1, self.cut is not None]

    @property
    def name(self):
        """The cell's name, the file-name prefix of its runs: a Table 1 cell's is its
        panel's and the ablation's the targets study's, so their saved runs are reused."""
        if self.ablation:
            return f"{self.setting}-4experts"
        return (self.setting + (f"-spread{self.spread}" if self.spread != 1 else "")
                + (f"-cut{self.cut}" if self.cut is not None else ""))


TABLE1_CELLS = tuple(Cell(s) for s in experts.SETTINGS) + (
    Cell(studies.DEGENERATE[0], ablation=True),)
"""The four panels of Figure 3 and the targets study's four-expert ablation, placed on the map."""
CANDIDATES = tuple(Cell(g, s, k) for g in KNOB_SETTINGS for s in (1, *SPREADS)
                   for k in (None, *CUT_LENGTHS[1:]) if (s, k) != (1, None))
"""Every knob setting whose separation was measured before the cells were chosen
(`python -m experiment.regime` prints them)."""
CHOSEN = (Cell("pendulum-length", 4), Cell("pendulum-length", 2), Cell("cartpole-length", 2),
          Cell("pendulum-length", 2, 8), Cell("cartpole-length", cut=2),
          Cell("pendulum-length", cut=2), Cell("pendulum-length", 2, 2),
          Cell("cartpole-length", 2, 8), Cell("cartpole-length", 2, 2), Cell("cartpole-length", 4))
"""The ten candidates run, chosen from their measured separations (docs/RESULTS.md) so that
with Table 1's five cells (0.041 to 3.37) the map covers 0.04 to 7 about evenly in log scale
within the budget of 200 runs: 0.049, 0.076, 0.131, 0.207, 0.252, 0.281, 0.353, 0.542,
1.708, 7.243. Spread 2 and 4 on each panel (the knob alone), the shortest cut on each panel,
and cuts of 8 and 2 states of the spread-2 sets; the other candidates sit within a few per
cent of a chosen cell's separation. Spreading alone barely separates the targets, except
where an expert fails: cartpole-length's 0.0008 m pole at s = 4 falls in 2 states, as
cartpole-mass's 0.001 kg cart does, so no expert outside the knobs was needed."""
CELLS = TABLE1_CELLS + CHOSEN
"""The cells of the map, in its JSON's order."""


def spread_sets_for(cells, executor=None, workers=None, progress=print):
    """The spread experts that `cells` need, {(setting, s): ExpertSet}, from
    ensure_spread_experts (the missing ones trained)."""
    out = {}
    for setting, s in sorted({(c.setting, c.spread) for c in cells if c.spread != 1}):
        out.update(ensure_spread_experts([setting], [s], executor, workers, progress=progress))
    return out


def cell_experts(cell, expert_sets, spread_sets):
    """The demonstrations of `cell` (an ExpertSet): from `expert_sets` (setting -> Table 1
    ExpertSet) and `spread_sets` ((setting, s) -> spread ExpertSet)."""
    full = (expert_sets[cell.setting] if cell.spread == 1
            else spread_sets[cell.setting, cell.spread])
    if cell.ablation:
        return studies.without_expert(full, studies.DEGENERATE[1])
    if cell.cut is not None:  # spreading keeps the order of the log-distances to the agent
        return cut_expert(full, farthest_expert(cell.setting), cell.cut)
    return full


SEPARATION_SEED = 0
"""Seed of the directions of every cell's separation (the same draws for every cell)."""


def separation(demonstrations, draws=studies.TARGET_DRAWS):
    """SW2²(mixture, barycenter) of the experts: studies.target_distances from the pooled
    demonstrations (the mixture) to the barycenter, standardised by the pool, K = 50
    directions, the mean of `draws` draws seeded by SEPARATION_SEED.

    >>> demo = np.random.default_rng(1).normal(size=(30, 2))
    >>> separation([demo, demo.copy()]) < 1e-12
    True
    """
    demos = [np.asarray(d, dtype=np.float64) for d in demonstrations]
    rng = np.random.default_rng(SEPARATION_SEED)
    return studies.target_distances(np.concatenate(demos), demos, rng, draws)["barycenter"]


def barycenter_points(demonstrations, n, rng, iterations=400):
    """`n` points approximating the experts' equal-weight sliced W2 barycenter, for drawing
    SMMOTIL's target (iterative distribution transfer [Rabin et al. 2011]): from a sample of
    the pool, per iteration one direction θ; the points' projections, sorted, move along θ
    to the mean over experts of the projected demonstrations' quantiles at the same levels
    (the 1D W2 barycenter, whose quantile function is the mean of the experts').

    >>> demos = [np.array([[0.0], [2.0]]), np.array([[4.0], [6.0]])]
    >>> x = barycenter_points(demos, 2, np.random.default_rng(0), iterations=1)
    >>> np.sort(x.ravel()).tolist()
    [2.0, 4.0]
    """
    demos = [np.asarray(e, dtype=np.float64) for e in demonstrations]
    pool = np.concatenate(demos)
    x = pool[rng.choice(len(pool), size=n)].copy()                      # (n, d)
    levels = (np.arange(n) + 0.5) / n
    for _ in range(iterations):
        theta = smmotil.sample_directions(1, x.shape[1], rng)[0]         # (d,)
        proj = x @ theta
        order = np.argsort(proj)
        target = np.mean([np.quantile(e @ theta, levels, method="inverted_cdf")
                          for e in demos], axis=0)                        # sorted barycenter
        x[order] += np.outer(target - proj[order], theta)
    return x


PICTURED = "cartpole-length-spread2-cut2"
"""The cell whose targets and final agents regime.json keeps in the plane of the first two
principal directions of its pooled (standardised) demonstrations: the cut cell whose
targets are farthest apart."""
PICTURE_POINTS = 200
"""Points drawn per target, and greedy states kept per final agent, in that picture."""


def picture(demonstrations, agents, rng):
    """The two targets and the final agents in the plane of the first two principal
    directions of the pooled demonstrations (standardised as the rewards see them).

    `agents` is {method: [greedy states (T, d) of each seed]}. Returns a JSON-ready dict:
    "mixture" and "barycenter" (PICTURE_POINTS points each: a sample of the pool, and
    barycenter_points), "agents" {method: [points of each seed]}, "explained" (the share of
    the pool's variance in each of the two directions).
    """
    scale = smmotil.Standardizer.fit(demonstrations)
    demos = [scale.transform(e) for e in demonstrations]
    pool = np.concatenate(demos)
    centre = pool.mean(axis=0)
    _, sv, vt = np.linalg.svd(pool - centre, full_matrices=False)
    plane = vt[:2].T                                                     # (d, 2)

    def project(x, n=PICTURE_POINTS):
        x = np.asarray(x)[np.linspace(0, len(x) - 1, min(n, len(x))).astype(int)]
        return np.round((x - centre) @ plane, 4).tolist()
    return {"mixture": project(pool[rng.permutation(len(pool))]),
            "barycenter": project(barycenter_points(demos, PICTURE_POINTS, rng)),
            "agents": {m: [project(scale.transform(x)) for x in runs_of]
                       for m, runs_of in agents.items()},
            "explained": (sv[:2] ** 2 / np.sum(sv ** 2)).tolist()}


# ---------------------------------------------------------------------------------------
# The study
# ---------------------------------------------------------------------------------------
SCALE = ("true_reward", "random")
"""The controls whose final scores give each environment's scale: the DQN trained on the
true reward on the agent's dynamics, and the random policy (the map's y is SMMOTIL − SCOTIL
over their difference)."""


def cells_for(settings):
    """The cells of CELLS on `settings` (panels), in the map's order."""
    return [c for c in CELLS if c.setting in settings]


def runs_per_seed(cells):
    """Runs the map holds per seed: both methods in every cell, and the SCALE controls once
    per environment of the cells."""
    env_names = {experts.SETTINGS[c.setting][0] for c in cells}
    return len(cells) * len(runs.METHODS) + len(env_names) * len(SCALE)


def run_regime(cells=CELLS, sweep_args=None, spread_sets=None):
    """The regime map: per cell, the separation of the targets (x), SMMOTIL − SCOTIL of the
    final score over `seeds` with its bootstrap interval and verdict (y, stats.study_cell),
    each method's d(barycenter) − d(mixture) at the end (studies.target_distances of the
    final agents' greedy states, mean and interval over seeds) and SMMOTIL − SCOTIL of it,
    and the final scores of the controls of SCALE; Holm's correction over all cells.

    `cells` is a list of Cells; `sweep_args` a prepare.Sweep (None: Sweep(), 10 seeds),
    whose expert_sets are the Table 1 demonstrations (default: the cached ones);
    `spread_sets` dict (setting, s) -> ExpertSet (default: ensure_spread_experts, training
    the missing ones). Saved runs are reused (by default those of the full reproduction
    and the targets study). Writes ``regime.json`` to results_dir and figures_dir
    (default: results_dir) and ``regime.png`` (figures.plot_regime); returns that dict.
    Raises RuntimeError naming the runs that crashed, after the others are saved, and writes
    nothing then.
    """
    if not isinstance(cells, (list, tuple)) or not cells or not all(
            isinstance(c, Cell) for c in cells):
        raise TypeError(f"cells must be a non-empty list of Cells, got {cells!r}")
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        raise ValueError(f"cells must be distinct, got {names}")
    settings = list(dict.fromkeys(c.setting for c in cells))
    env_names = list(dict.fromkeys(experts.SETTINGS[g][0] for g in settings))
    with prepare.prepared(sweep.check_names("settings", settings, experts.SETTINGS), sweep_args,
                          runs_per_seed=runs_per_seed(cells)) as sw:
        seeds, config = sw.seeds, sw.config
        start = time.perf_counter()
        if spread_sets is None:
            spread_sets = spread_sets_for(cells, sw.executor, sw.workers, sw.progress)
        missing = sorted({(c.setting, c.spread) for c in cells if c.spread != 1}
                         - set(spread_sets))
        if missing:
            raise ValueError(f"spread_sets has no experts for {missing}")
        demos = {c.name: cell_experts(c, sw.expert_sets, spread_sets) for c in cells}
        tasks = {}
        for c in cells:
            for m in runs.METHODS:
                for s in seeds:
                    tasks[c.name, m, s] = runs.make_task(c.setting, m, s, config,
                                                         demos[c.name], name=c.name)
        for env_name in env_names:
            for kind in SCALE:
                for s in seeds:
                    tasks[env_name, kind, s] = runs.make_task(env_name, kind, s, config)
        results, computed = sw.run_all(tasks)

        def final(key):
            return runs.final_score(results[key], config)
        rng = np.random.default_rng(np.random.SeedSequence([len(seeds), 26]))
        study = {"seeds": seeds, "draws": studies.TARGET_DRAWS,
                 "config": sweep.canonical(dataclasses.asdict(config)),
                 "scale": {e: {k: float(np.mean([final((e, k, s)) for s in seeds]))
                               for k in SCALE} for e in env_names},
                 "cells": {}}
        for c in cells:
            expert_set = demos[c.name]
            entry = {"setting": c.setting, "knob": c.knob, "spread": c.spread, "cut": c.cut,
                     "experts": [m["params"] for m in expert_set.meta],
                     "demo_lengths": [len(x) for x in expert_set.states],
                     "expert_eval_returns": [m.get("eval_return_mean") for m in expert_set.meta],
                     "separation": separation(expert_set.states)}
            score = {m: [final((c.name, m, s)) for s in seeds] for m in runs.METHODS}
            entry["score"] = stats.study_cell(score["scotil"], score["smmotil"], config, rng)
            entry["final"] = score
            delta = {}
            entry["bary_minus_mix"] = {}
            for m in runs.METHODS:
                d = [studies.target_distances(results[c.name, m, s]["greedy_states"],
                                              list(expert_set.states), rng) for s in seeds]
                delta[m] = [x["barycenter"] - x["mixture"] for x in d]
                entry["bary_minus_mix"][m] = {"per_seed": delta[m], **stats.bootstrap_mean(
                    delta[m], config.bootstrap_samples, config.confidence, rng)}
            entry["nearness"] = stats.bootstrap_difference(
                delta["smmotil"], delta["scotil"], config.bootstrap_samples,
                config.confidence, rng)
            study["cells"][c.name] = entry
            if c.name == PICTURED:
                study["picture"] = {"cell": c.name, **picture(
                    expert_set.states, {m: [results[c.name, m, s]["greedy_states"]
                                            for s in seeds] for m in runs.METHODS}, rng)}
        scores = {"map": {name: e["score"] for name, e in study["cells"].items()}}
        study["n_cells"], study["expected_by_chance"] = stats.mark_holm(
            scores, 1.0 - config.confidence)
        study["confidence"] = config.confidence
        study["code"] = sweep.code_digests(runs.code_files("smmotil"))
        sw.write(study, "regime.json", figures.plot_regime, computed, start)
    return study


def format_regime(study):
    """The map as a Markdown table, one row per cell, in order of separation; "competence"
    is figures.expert_competence of the cell's experts (below figures.FAILING: an expert
    fails its own task; "–" where the experts carry no evaluation return)."""
    lines = ["| cell | spread s | cut k | demo lengths | competence | separation | "
             "SMMOTIL − SCOTIL [95 % CI] | verdict | Holm | d(bary) − d(mix): SCOTIL / SMMOTIL | "
             "SMMOTIL − SCOTIL of it | true-reward DQN / random |",
             "|---|---|---|---|---:|---:|---|---|---|---|---|---:|"]
    order = sorted(study["cells"].items(), key=lambda item: item[1]["separation"])
    for name, e in order:
        t, n, d = e["score"], e["nearness"], e["bary_minus_mix"]
        scale = study["scale"][experts.SETTINGS[e["setting"]][0]]
        returns = e["expert_eval_returns"]  # None where an expert was never evaluated
        competence = ("–" if None in returns else
                      f"{figures.expert_competence(returns, **scale):+.2f}")
        lines.append(
            f"| {name} | {e['spread']} | {e['cut'] or '–'} | {e['demo_lengths']} | "
            f"{competence} | "
            f"{e['separation']:.3f} | "
            f"{t['difference']:+.1f} [{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] | "
            f"{t['verdict']} | {'yes' if t['holm_significant'] else 'no'} | "
            f"{d['scotil']['mean']:+.3f} / {d['smmotil']['mean']:+.3f} | "
            f"{n['difference']:+.3f} [{n['ci_low']:+.3f}, {n['ci_high']:+.3f}] | "
            f"{scale['true_reward']:.1f} / {scale['random']:.1f} |")
    lines.append(f"\n{study['n_cells']} cells at {study['confidence']:.0%}: chance alone makes "
                 f"about {study['expected_by_chance']:.1f} of them significant.")
    return "\n".join(lines)


def candidate_separations(cells=CANDIDATES + TABLE1_CELLS, expert_sets=None, spread_sets=None):
    """The separation of each cell's targets, with no run: {cell name: SW2²}, None for a
    cut no shorter than the demonstration it cuts. Default demonstrations: the cached ones
    (spread experts trained if missing)."""
    if expert_sets is None:
        expert_sets = experts.ensure_experts(list(dict.fromkeys(c.setting for c in cells)))
    if spread_sets is None:
        spread_sets = spread_sets_for(cells)
    out = {}
    for c in cells:
        whole = cell_experts(Cell(c.setting, c.spread), expert_sets, spread_sets)
        if c.cut is not None and c.cut >= len(whole.states[farthest_expert(c.setting)]):
            out[c.name] = None
        else:
            out[c.name] = separation(cell_experts(c, expert_sets, spread_sets).states)
    return out


if __name__ == "__main__":  # the separations from which CELLS were chosen, no runs
    for name, value in sorted(candidate_separations().items(), key=lambda x: x[1] or np.inf):
        print(f"{name:32s} " + ("cut no shorter than the demonstration" if value is None
                                else f"{value:.3f}"))
