"""Statistics of the experiment: per-seed scores, intervals, the verdicts and their tables.

experiment/figure3.py runs the experiment; this file turns its runs into what the README reports.
Every interval is a percentile bootstrap over seeds with each group resampled on its own
(the seeds of SCOTIL and SMMOTIL are independent replicates, so no pairing is assumed).

    moving_average, instability                 -- one run's curve and its jumps
    bootstrap_mean, bootstrap_difference        -- one or two groups of per-seed scores
    spread_ratio                                -- the ratio of two groups' spreads
    claim_verdict, variance_verdict, holm       -- the words of each verdict; multiplicity
    summarize, format_verdict, format_experts   -- the Figure 3 summary and its tables
    study_cell, format_sensitivity              -- the sensitivity study's cells and table
"""

from __future__ import annotations

import numpy as np

from experiment import sweep
from experiment.runs import METHODS, final_score


SCORES = {
    "final": "mean true return of the last `final_window` episodes (where the run ends up)",
    "whole_run": "mean true return over all episodes (the paper's 'constantly higher "
                 "through the episodes': learning speed counts)",
}
"""The two per-seed scores of a run that the summary compares."""


def moving_average(x, window):
    """Trailing mean over `window` episodes (over the episodes so far for the first ones).

    >>> moving_average([1.0, 3.0, 5.0, 7.0], 2).tolist()
    [1.0, 2.0, 4.0, 6.0]
    """
    window = sweep.check_int("window", window, 1)
    x = np.asarray(x, dtype=np.float64)
    c = np.concatenate(([0.0], np.cumsum(x)))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def instability(returns):
    """Within-run instability: the mean |R_{e+1} − R_e| of the true episode return over the
    second half of a run.

    The second half, because the first is the learning phase, where large changes are
    progress, not instability; absolute episode-to-episode changes, because they measure
    how much a policy that has (mostly) converged still jumps, independently of its level.

    >>> float(instability([0.0, 0.0, 1.0, 3.0, 2.0]))
    1.5
    """
    returns = np.asarray(returns, dtype=np.float64)
    if returns.ndim != 1 or len(returns) < 4:
        raise ValueError(f"returns must be 1D with >= 4 episodes, got shape {returns.shape}")
    return np.mean(np.abs(np.diff(returns[len(returns) // 2:])))


def bootstrap_difference(a, b, samples, confidence, rng):
    """Percentile bootstrap interval of mean(a) − mean(b), each group resampled on its own.

    The two-sided percentile-bootstrap p-value of "no difference" comes from the same
    resamples: p = 2·min(P*(diff <= 0), P*(diff >= 0)) (with the +1 correction), so that
    p < 1 − `confidence` exactly when the interval excludes 0, up to ties. Also returns
    Welch's t statistic and its Welch–Satterthwaite degrees of freedom (no p-value: that
    needs the Student-t CDF, which numpy does not provide).

    >>> out = bootstrap_difference([3.0, 4.0, 5.0], [1.0, 1.0, 1.0], 100, 0.9,
    ...                            np.random.default_rng(0))
    >>> out["difference"], out["ci_low"] > 0
    (3.0, True)
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    ia = rng.integers(len(a), size=(samples, len(a)))
    ib = rng.integers(len(b), size=(samples, len(b)))
    diffs = a[ia].mean(axis=1) - b[ib].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(diffs, [tail, 1.0 - tail])
    side = min(np.sum(diffs <= 0), np.sum(diffs >= 0))
    p_value = min(1.0, 2 * (side + 1) / (samples + 1))
    if min(len(a), len(b)) > 1:
        va = a.var(ddof=1) / len(a)
        vb = b.var(ddof=1) / len(b)
    else:
        va = vb = np.nan
    t = df = np.nan
    if va + vb > 0:
        t = (a.mean() - b.mean()) / np.sqrt(va + vb)
        df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    return {"difference": float(a.mean() - b.mean()), "ci_low": float(lo), "ci_high": float(hi),
            "p_value": float(p_value), "welch_t": float(t), "welch_df": float(df)}


def bootstrap_mean(a, samples, confidence, rng):
    """Mean of `a` with its percentile bootstrap interval: {"mean", "ci_low", "ci_high"}.

    >>> out = bootstrap_mean([1.0, 2.0, 3.0], 200, 0.9, np.random.default_rng(0))
    >>> out["mean"], 1.0 <= out["ci_low"] <= out["ci_high"] <= 3.0
    (2.0, True)
    """
    a = np.asarray(a, float)
    means = a[rng.integers(len(a), size=(samples, len(a)))].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(means, [tail, 1.0 - tail])
    return {"mean": float(a.mean()), "ci_low": float(lo), "ci_high": float(hi)}


def spread_ratio(a, b, samples, confidence, rng):
    """Ratio of the across-seed standard deviations std(a) / std(b) (ddof = 1), with a
    percentile bootstrap interval (each group resampled on its own).

    The paper's "SCOTIL presents a higher variance" is a claim about this ratio with a =
    SCOTIL's and b = SMMOTIL's per-seed scores: above 1 where the claim holds. A resample
    whose b has no spread gives an infinite ratio, which the interval keeps (it picks
    order statistics, no interpolation).

    >>> out = spread_ratio([0.0, 2.0, 4.0], [0.0, 1.0, 2.0], 200, 0.9, np.random.default_rng(0))
    >>> out["ratio"]
    2.0
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if min(len(a), len(b)) < 2:
        raise ValueError(f"spread_ratio needs >= 2 values per group, got {len(a)} and {len(b)}")
    ia = rng.integers(len(a), size=(samples, len(a)))
    ib = rng.integers(len(b), size=(samples, len(b)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = a[ia].std(axis=1, ddof=1) / b[ib].std(axis=1, ddof=1)
        ratio = a.std(ddof=1) / b.std(ddof=1)
    ratios = np.where(np.isnan(ratios), 1.0, ratios)  # 0/0: both without spread, equal
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(ratios, [tail, 1.0 - tail], method="inverted_cdf")
    return {"ratio": float(ratio), "ci_low": float(lo), "ci_high": float(hi)}


def claim_verdict(test):
    """The words for SMMOTIL − SCOTIL: above 0 with the whole interval is the paper's claim."""
    if test["ci_low"] > 0:
        return "SMMOTIL above SCOTIL (paper's claim holds)"
    if test["ci_high"] < 0:
        return "SCOTIL above SMMOTIL (paper's claim reversed)"
    return "no significant difference (claim not supported)"


def variance_verdict(low, high, neutral):
    """The words for a SCOTIL-over-SMMOTIL statistic whose "no difference" value is `neutral`
    (1 for the spread ratio, 0 for the instability difference)."""
    if low > neutral:
        return "SCOTIL more variable (paper's claim holds)"
    if high < neutral:
        return "SMMOTIL more variable (paper's claim reversed)"
    return "no significant difference (claim not supported)"


def holm(p_values, alpha=0.05):
    """Holm's step-down correction: which of m tests stay significant at family level α.

    Sort the p-values p_(1) <= ... <= p_(m); reject while p_(k) <= α / (m − k + 1) and stop
    at the first that is not. Controls the chance of any false "significant" over the
    family (Holm 1979), without assuming the tests independent.

    >>> holm([0.01, 0.04, 0.03, 0.005], alpha=0.05)
    [True, False, False, True]
    """
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1 or np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError(f"p_values must be a 1D list of numbers in [0, 1], got {p_values!r}")
    keep = np.zeros(len(p), dtype=bool)
    for k, i in enumerate(np.argsort(p, kind="stable")):
        if p[i] > alpha / (len(p) - k):
            break
        keep[i] = True
    return keep.tolist()


# ---------------------------------------------------------------------------------------
# The summary of Figure 3
# ---------------------------------------------------------------------------------------
def summarize(panels, seeds, config):
    """Per panel and run kind: moving-average curves (mean, std over seeds), the two scores
    of SCORES (mean, population std over seeds, per seed), the normalised final score
    (random = 0, the better true-reward DQN = 1), and for each score the bootstrap interval
    of SMMOTIL − SCOTIL with the verdict on the paper's claim.

    Parameters
    ----------
    panels : dict setting -> {"env": str, "runs": {method: list of histories, one per seed}}
        Each history has "return" (episodes,), "length" (episodes,), and for the imitation
        methods "imitation_return" (episodes,).
    seeds : list of int, the seeds the runs belong to
    config : the experiment's config; its final_window, moving_window, bootstrap_samples,
        confidence and episodes are read.
    """
    rng = np.random.default_rng(np.random.SeedSequence([len(seeds), config.bootstrap_samples]))
    out = {"seeds": list(seeds), "scores": SCORES, "settings": {}}
    for setting, panel in panels.items():
        entry = {"env": panel["env"], "methods": {}}
        per_seed = {}
        for m, runs in panel["runs"].items():
            if not runs:
                continue
            curves = np.array([moving_average(r["return"], config.moving_window) for r in runs])
            per_seed[m] = {"final": np.array([final_score(r, config) for r in runs]),
                           "whole_run": np.array([np.mean(r["return"]) for r in runs])}
            stats = {"n_seeds": len(runs), "curve_mean": curves.mean(axis=0).tolist(),
                     "curve_std": curves.std(axis=0).tolist()}
            for kind, x in per_seed[m].items():
                stats[f"{kind}_mean"] = float(x.mean())
                stats[f"{kind}_std"] = float(x.std())
                stats[f"{kind}_per_seed"] = x.tolist()
            stats["mean_imitation_reward_per_step"] = None
            if m in METHODS:
                imitation = np.sum([np.sum(r["imitation_return"]) for r in runs])
                steps = np.sum([np.sum(r["length"]) for r in runs])
                stats["mean_imitation_reward_per_step"] = float(imitation / steps)
            entry["methods"][m] = stats
        uppers = [k for k in ("true_reward", "true_reward_matched") if k in per_seed]
        if "random" in per_seed and uppers:
            best = max(uppers, key=lambda k: per_seed[k]["final"].mean())
            lo, hi = per_seed["random"]["final"].mean(), per_seed[best]["final"].mean()
            entry["normaliser"] = best
            for m, x in per_seed.items():
                entry["methods"][m]["normalised_score"] = float((x["final"].mean() - lo) / (hi - lo))
        if "scotil" in per_seed and "smmotil" in per_seed:
            for kind in SCORES:
                test = bootstrap_difference(per_seed["smmotil"][kind], per_seed["scotil"][kind],
                                            config.bootstrap_samples, config.confidence, rng)
                test["verdict"] = claim_verdict(test)
                entry["smmotil_minus_scotil" + ("" if kind == "final" else f"_{kind}")] = test
            if len(seeds) >= 2 and config.episodes >= 4:  # what its two statistics need
                entry["variance_claim"] = _variance_claim(panel["runs"], per_seed, config, rng)
        out["settings"][setting] = entry
    return out


def _variance_claim(runs, per_seed, config, rng):
    """The paper's "SCOTIL's method presents a higher variance in rewards, and is unstable":
    across seeds (spread_ratio of the final scores) and within runs (instability)."""
    spread = spread_ratio(per_seed["scotil"]["final"], per_seed["smmotil"]["final"],
                          config.bootstrap_samples, config.confidence, rng)
    spread["verdict"] = variance_verdict(spread["ci_low"], spread["ci_high"], 1.0)
    within = {m: np.array([instability(r["return"]) for r in runs[m]]) for m in METHODS}
    jumps = bootstrap_difference(within["scotil"], within["smmotil"],
                                 config.bootstrap_samples, config.confidence, rng)
    jumps["scotil_mean"] = float(within["scotil"].mean())
    jumps["smmotil_mean"] = float(within["smmotil"].mean())
    jumps["verdict"] = variance_verdict(jumps["ci_low"], jumps["ci_high"], 0.0)
    return {"spread_ratio_scotil_over_smmotil": spread,
            "instability_scotil_minus_smmotil": jumps}


def format_verdict(summary):
    """The verdict table (paper claims vs this run) as plain text."""
    lines = [f"{'setting':17s} {'run':19s} {'final mean':>10s} {'std':>7s} {'norm.':>6s} "
             f"{'whole-run mean':>14s} {'std':>7s}"]
    for setting, entry in summary["settings"].items():
        for m, s in entry["methods"].items():
            norm = s.get("normalised_score")
            norm = "" if norm is None else f"{norm:6.2f}"
            lines.append(f"{setting:17s} {m:19s} {s['final_mean']:10.1f} {s['final_std']:7.1f} "
                         f"{norm:>6s} {s['whole_run_mean']:14.1f} {s['whole_run_std']:7.1f}")
        for key, label in (("smmotil_minus_scotil", "final"),
                           ("smmotil_minus_scotil_whole_run", "whole run")):
            t = entry.get(key)
            if t:
                lines.append(f"{setting:17s} SMMOTIL−SCOTIL, {label}: {t['difference']:+.1f} "
                             f"[{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] -> {t['verdict']}")
        v = entry.get("variance_claim")
        if v:
            r = v["spread_ratio_scotil_over_smmotil"]
            d = v["instability_scotil_minus_smmotil"]
            lines.append(f"{setting:17s} seed spread SCOTIL/SMMOTIL: {r['ratio']:.2f} "
                         f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}] -> {r['verdict']}")
            lines.append(f"{setting:17s} instability SCOTIL−SMMOTIL: {d['difference']:+.1f} "
                         f"[{d['ci_low']:+.1f}, {d['ci_high']:+.1f}] -> {d['verdict']}")
    return "\n".join(lines)


def format_experts(expert_sets):
    """The table of the experts (Table 1 with what was measured) as plain text."""
    lines = [f"{'setting':16s} {'parameters':34s} {'eval return':>11s} {'demo return':>11s} "
             f"{'demo length':>11s} {'train s':>8s}"]
    for setting, expert_set in expert_sets.items():
        for m in expert_set.meta:
            lines.append(f"{setting:16s} {str(m['params']):34s} {m['eval_return_mean']:11.1f} "
                         f"{m['demo_return']:11.1f} {m['demo_length']:11d} {m['seconds']:8.1f}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# The sensitivity study's cells
# ---------------------------------------------------------------------------------------
def study_cell(scotil, smmotil, config, rng):
    """One cell of the sensitivity study: SMMOTIL − SCOTIL of per-seed scores, its bootstrap
    interval and p-value (for the Holm correction), the verdict and the two means."""
    test = bootstrap_difference(smmotil, scotil, config.bootstrap_samples, config.confidence, rng)
    test["verdict"] = claim_verdict(test)
    test["scotil_mean"] = float(np.mean(scotil))
    test["smmotil_mean"] = float(np.mean(smmotil))
    return test


def mark_holm(cells, alpha):
    """Add "holm_significant" to every cell of {panel: {choice: cell}}, Holm over the table,
    and return (number of cells, how many of them chance alone would make significant)."""
    flat = [cell for panel in cells.values() for cell in panel.values()]
    for cell, keep in zip(flat, holm([c["p_value"] for c in flat], alpha)):
        cell["holm_significant"] = keep
    return len(flat), len(flat) * alpha


def format_sensitivity(study):
    """The sensitivity table as Markdown: panel × choice -> difference [interval], verdict,
    and whether the cell stays significant after Holm's correction over the whole table."""
    lines = ["| panel | choice | SMMOTIL − SCOTIL | 95 % interval | verdict | Holm |",
             "|---|---|---:|---:|---|---|"]
    for setting, cells in study["cells"].items():
        for c, t in cells.items():
            holm_mark = "yes" if t.get("holm_significant") else "no"
            lines.append(f"| {setting} | {c} | {t['difference']:+.1f} | "
                         f"[{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] | {t['verdict']} | "
                         f"{holm_mark} |")
    if "n_cells" in study:
        lines.append(f"\n{study['n_cells']} cells at {study['confidence']:.0%}: chance alone "
                     f"makes about {study['expected_by_chance']:.1f} of them significant.")
    return "\n".join(lines)
