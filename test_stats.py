"""Tests of stats.py: each statistic against an independent computation (SciPy's bootstrap
and Welch test, the formula on a tiny case, Holm by hand), and the verdict end to end, from
hand-made runs with a known answer to the words of the table."""

from types import SimpleNamespace

import numpy as np
import pytest

import stats

CONFIG = SimpleNamespace(episodes=6, final_window=2, moving_window=2, bootstrap_samples=4000,
                         confidence=0.95)
SEEDS = [0, 1, 2, 3]
HOLDS, REVERSED, NONE = ("SMMOTIL above SCOTIL (paper's claim holds)",
                         "SCOTIL above SMMOTIL (paper's claim reversed)",
                         "no significant difference (claim not supported)")


def _run(returns):
    returns = np.asarray(returns, dtype=float)
    return {"return": returns, "length": np.full(len(returns), 10),
            "imitation_return": np.full(len(returns), 5.0)}


def _late(s):
    """A run that starts at −100 for 4 episodes and ends at 10 + s for the last 2: its final
    score (10 + s) is above a flat run's, its whole-run score far below."""
    return _run([-100.0] * 4 + [10.0 + s] * 2)


def _flat(s):
    return _run([float(s)] * 6)


def _summary(smmotil, scotil, config=CONFIG, extra=None):
    runs = {"scotil": [scotil(s) for s in SEEDS], "smmotil": [smmotil(s) for s in SEEDS]}
    runs.update(extra or {})
    return stats.summarize({"pendulum-length": {"env": "Pendulum", "runs": runs}}, SEEDS, config)


# ---------------------------------------------------------------------------------------
# One run's curve and its jumps
# ---------------------------------------------------------------------------------------
def test_moving_average_is_the_trailing_mean_over_the_episodes_so_far():
    x = np.array([1.0, 3.0, 5.0, 7.0, 9.0])
    assert np.allclose(stats.moving_average(x, 3), [1.0, 2.0, 3.0, 5.0, 7.0], rtol=0, atol=1e-12)
    assert np.allclose(stats.moving_average(x, 1), x, rtol=0, atol=1e-12)
    assert np.allclose(stats.moving_average(x, 10), np.cumsum(x) / np.arange(1, 6), atol=1e-12)


@pytest.mark.parametrize("window, error", [(0, ValueError), (2.0, TypeError), (True, TypeError)])
def test_moving_average_refuses_a_bad_window_naming_it(window, error):
    with pytest.raises(error, match=r"\bwindow\b"):
        stats.moving_average([1.0, 2.0], window)


def test_a_bad_window_message_says_what_was_given():
    with pytest.raises(TypeError, match=r"\(float\)"):
        stats.moving_average([1.0, 2.0], 2.0)


def test_instability_is_the_mean_absolute_change_over_the_second_half():
    assert stats.instability([0.0, 0.0, 1.0, 3.0, 2.0]) == 1.5     # second half: 1, 3, 2
    assert stats.instability([0.0, 100.0, 5.0, 5.0, 5.0, 6.0]) == pytest.approx(0.5)
    assert stats.instability(np.full(8, 3.0)) == 0.0
    returns = np.r_[np.linspace(-1000, 0, 50), 10 * (-1.0) ** np.arange(50)]
    assert stats.instability(returns) == pytest.approx(20.0)


@pytest.mark.parametrize("returns", [[1.0, 2.0, 3.0], np.ones((4, 2))])
def test_instability_refuses_fewer_than_four_episodes_naming_returns(returns):
    with pytest.raises(ValueError, match=r"\breturns\b"):
        stats.instability(returns)


# ---------------------------------------------------------------------------------------
# Each statistic against an independent computation
# ---------------------------------------------------------------------------------------
def _groups():
    rng = np.random.default_rng(7)
    return rng.normal(3.0, 2.0, 9), rng.normal(1.0, 1.0, 7)


def _tolerance(a, b):
    """Five Monte Carlo standard errors of the difference of two percentile estimates of a
    2.5 % quantile from 20 000 resamples each (sd ≈ 0.019 σ* each, σ* the bootstrap sd)."""
    sigma = np.sqrt(a.var() / len(a) + (b.var() / len(b) if b is not None else 0.0))
    return 5 * np.sqrt(2) * 0.019 * sigma


def test_bootstrap_difference_interval_matches_scipys_with_each_group_resampled_alone():
    scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's bootstrap is the oracle")
    a, b = _groups()
    ours = stats.bootstrap_difference(a, b, 20000, 0.95, np.random.default_rng(1))
    theirs = scipy_stats.bootstrap((a, b), lambda x, y, axis: x.mean(axis) - y.mean(axis),
                                   paired=False, vectorized=True, n_resamples=20000,
                                   confidence_level=0.95, method="percentile",
                                   random_state=np.random.default_rng(2)).confidence_interval
    assert ours["difference"] == pytest.approx(a.mean() - b.mean(), abs=1e-12)
    assert ours["ci_low"] == pytest.approx(theirs.low, abs=_tolerance(a, b))
    assert ours["ci_high"] == pytest.approx(theirs.high, abs=_tolerance(a, b))
    paired_width = np.quantile(a[:7] - b, 0.975) - np.quantile(a[:7] - b, 0.025)
    assert ours["ci_high"] - ours["ci_low"] < paired_width  # not a pairing of the seeds


def test_bootstrap_difference_welch_statistic_and_degrees_of_freedom_match_scipy():
    scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's Welch test is the oracle")
    a, b = _groups()
    ours = stats.bootstrap_difference(a, b, 10, 0.95, np.random.default_rng(1))
    theirs = scipy_stats.ttest_ind(a, b, equal_var=False)
    assert ours["welch_t"] == pytest.approx(theirs.statistic, rel=1e-12)
    assert ours["welch_df"] == pytest.approx(theirs.df, rel=1e-12)


def test_bootstrap_difference_p_value_is_the_two_sided_percentile_p_with_plus_one():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.5, 3.5])
    out = stats.bootstrap_difference(a, b, 5000, 0.95, np.random.default_rng(3))
    rng = np.random.default_rng(3)  # the same draws, in the same order
    diffs = (a[rng.integers(3, size=(5000, 3))].mean(1) - b[rng.integers(3, size=(5000, 3))].mean(1))
    side = min(np.sum(diffs <= 0), np.sum(diffs >= 0))
    assert out["p_value"] == pytest.approx(2 * (side + 1) / 5001, abs=1e-15)
    assert (out["ci_low"], out["ci_high"]) == tuple(np.quantile(diffs, [0.025, 0.975]))
    far = stats.bootstrap_difference([10.0, 11.0, 12.0], [0.0, 1.0, 0.5], 999, 0.95,
                                     np.random.default_rng(0))
    assert far["p_value"] == pytest.approx(2 / 1000)  # no resample at or below 0
    same = stats.bootstrap_difference([1.0, 1.0], [1.0, 1.0], 99, 0.95, np.random.default_rng(0))
    assert same["p_value"] == 1.0 and np.isnan(same["welch_t"]) and np.isnan(same["welch_df"])


def test_bootstrap_difference_without_spread_to_estimate_has_no_welch_statistic():
    out = stats.bootstrap_difference([3.0], [1.0, 2.0], 50, 0.9, np.random.default_rng(0))
    assert out["difference"] == 1.5 and np.isnan(out["welch_t"]) and np.isnan(out["welch_df"])


def test_p_value_below_one_minus_confidence_exactly_when_the_interval_excludes_zero():
    rng = np.random.default_rng(0)
    for shift in np.linspace(0.0, 2.0, 21):
        a, b = rng.normal(shift, 1.0, 8), rng.normal(0.0, 1.0, 8)
        out = stats.bootstrap_difference(a, b, 2000, 0.9, np.random.default_rng(1))
        excludes = out["ci_low"] > 0 or out["ci_high"] < 0
        assert excludes == (out["p_value"] < 0.1), (shift, out)


def test_bootstrap_mean_interval_matches_scipys():
    scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's bootstrap is the oracle")
    a, _ = _groups()
    ours = stats.bootstrap_mean(a, 20000, 0.9, np.random.default_rng(1))
    theirs = scipy_stats.bootstrap((a,), np.mean, n_resamples=20000, confidence_level=0.9,
                                   method="percentile",
                                   random_state=np.random.default_rng(2)).confidence_interval
    assert ours["mean"] == pytest.approx(a.mean(), abs=1e-12)
    assert ours["ci_low"] == pytest.approx(theirs.low, abs=_tolerance(a, None))
    assert ours["ci_high"] == pytest.approx(theirs.high, abs=_tolerance(a, None))


def test_spread_ratio_is_the_ratio_of_sample_stds_with_scipys_interval():
    scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's bootstrap is the oracle")
    assert stats.spread_ratio([0.0, 2.0, 4.0], [0.0, 1.0, 2.0], 10, 0.9,
                              np.random.default_rng(0))["ratio"] == 2.0
    assert stats.spread_ratio([0.0, 3.0], [0.0, 1.0, 2.0], 10, 0.9,
                              np.random.default_rng(0))["ratio"] == pytest.approx(
        np.sqrt(4.5) / 1.0, rel=1e-15)  # ddof = 1 in both groups
    rng = np.random.default_rng(5)
    a, b = rng.normal(0.0, 3.0, 30), rng.normal(5.0, 1.0, 25)
    ours = stats.spread_ratio(a, b, 20000, 0.95, np.random.default_rng(1))
    theirs = scipy_stats.bootstrap(
        (a, b), lambda x, y, axis: x.std(axis=axis, ddof=1) / y.std(axis=axis, ddof=1),
        paired=False, vectorized=True, n_resamples=20000, confidence_level=0.95,
        method="percentile", random_state=np.random.default_rng(2)).confidence_interval
    sigma = 3.0 * np.sqrt(0.5 / 30 + 0.5 / 25)  # delta method: sd of the ratio
    assert ours["ci_low"] == pytest.approx(theirs.low, abs=5 * np.sqrt(2) * 0.019 * sigma)
    assert ours["ci_high"] == pytest.approx(theirs.high, abs=5 * np.sqrt(2) * 0.019 * sigma)


def test_spread_ratio_without_spread_is_one_when_both_and_infinite_when_one():
    both = stats.spread_ratio([2.0, 2.0], [5.0, 5.0], 100, 0.9, np.random.default_rng(0))
    assert (both["ci_low"], both["ci_high"]) == (1.0, 1.0)
    one = stats.spread_ratio([0.0, 1.0, 2.0], [5.0, 5.0], 100, 0.9, np.random.default_rng(0))
    assert one["ratio"] == np.inf and one["ci_high"] == np.inf


def test_spread_ratio_refuses_a_group_of_one():
    with pytest.raises(ValueError, match=r"\bspread_ratio\b"):
        stats.spread_ratio([1.0], [1.0, 2.0], 10, 0.9, np.random.default_rng(0))


@pytest.mark.parametrize("p, alpha, expected", [
    ([0.01, 0.04, 0.03, 0.005], 0.05, [True, False, False, True]),  # 0.005, 0.01 pass; 0.03 > 0.025
    ([0.001, 0.03, 0.031], 0.05, [True, False, False]),  # stops at 0.03 > 0.025: 0.031 <= 0.05 too late
    ([0.025, 0.05], 0.05, [True, True]),                  # <= at each threshold
    ([0.026, 0.01], 0.05, [True, True]),                  # sorted: 0.01 <= 0.025, 0.026 <= 0.05
    ([0.2, 0.3], 0.05, [False, False]),
    ([0.04], 0.05, [True]),
    ([0.03, 0.03, 0.03], 0.1, [True, True, True]),         # ties: 0.03 <= 0.1/3
    ([], 0.05, []),
])
def test_holm_on_hand_computed_cases(p, alpha, expected):
    assert stats.holm(p, alpha) == expected


@pytest.mark.parametrize("p", [[0.1, 1.5], [-0.1], [np.nan], [[0.1, 0.2]]])
def test_holm_refuses_values_that_are_not_p_values_naming_them(p):
    with pytest.raises(ValueError, match=r"\bp_values\b"):
        stats.holm(p)


@pytest.mark.parametrize("low, high, words", [(0.1, 2.0, HOLDS), (-2.0, -0.1, REVERSED),
                                              (-1.0, 1.0, NONE), (0.0, 1.0, NONE),
                                              (-1.0, 0.0, NONE)])
def test_claim_verdict_reads_the_interval_of_smmotil_minus_scotil(low, high, words):
    assert stats.claim_verdict({"ci_low": low, "ci_high": high}) == words


@pytest.mark.parametrize("low, high, neutral, start", [
    (1.1, 3.0, 1.0, "SCOTIL more variable"), (0.2, 0.9, 1.0, "SMMOTIL more variable"),
    (1.0, 2.0, 1.0, "no significant"), (0.5, 1.0, 1.0, "no significant"),
    (0.1, 2.0, 0.0, "SCOTIL more variable"), (-2.0, -0.1, 0.0, "SMMOTIL more variable"),
])
def test_variance_verdict_reads_the_interval_against_its_neutral_value(low, high, neutral, start):
    assert stats.variance_verdict(low, high, neutral).startswith(start)


# ---------------------------------------------------------------------------------------
# The verdict end to end: known answers through summarize and format_verdict
# ---------------------------------------------------------------------------------------
def test_summary_scores_are_the_final_window_and_whole_run_means():
    entry = _summary(_late, _flat)["settings"]["pendulum-length"]
    smm, sco = entry["methods"]["smmotil"], entry["methods"]["scotil"]
    final = [10.0 + s for s in SEEDS]
    whole = [(-400.0 + 2 * (10.0 + s)) / 6 for s in SEEDS]
    assert smm["final_per_seed"] == final and smm["whole_run_per_seed"] == pytest.approx(whole)
    assert smm["final_mean"] == np.mean(final) and smm["final_std"] == np.std(final)
    assert smm["whole_run_mean"] == pytest.approx(np.mean(whole))
    assert smm["whole_run_std"] == pytest.approx(np.std(whole))
    assert sco["final_per_seed"] == sco["whole_run_per_seed"] == [0.0, 1.0, 2.0, 3.0]
    assert smm["n_seeds"] == 4 and smm["mean_imitation_reward_per_step"] == 0.5
    assert sco["curve_mean"] == [1.5] * 6 and sco["curve_std"] == [np.std(SEEDS)] * 6
    assert smm["curve_mean"][:4] == [-100.0] * 4 and smm["curve_mean"][4] == pytest.approx(-44.25)


@pytest.mark.parametrize("smmotil, scotil, final, whole", [
    (_late, _flat, HOLDS, REVERSED),      # ends higher, got there slowly
    (_flat, _late, REVERSED, HOLDS),
    (lambda s: _run([50.0 + s] * 6), _flat, HOLDS, HOLDS),   # clearly above
    (_flat, lambda s: _run([50.0 + s] * 6), REVERSED, REVERSED),  # clearly below
    (_flat, _flat, NONE, NONE),           # equal
])
def test_the_verdict_reads_the_sign_of_smmotil_minus_scotil_for_each_score(
        smmotil, scotil, final, whole):
    entry = _summary(smmotil, scotil)["settings"]["pendulum-length"]
    for key, words, kind in (("smmotil_minus_scotil", final, "final"),
                             ("smmotil_minus_scotil_whole_run", whole, "whole_run")):
        t = entry[key]
        expected = (entry["methods"]["smmotil"][f"{kind}_mean"]
                    - entry["methods"]["scotil"][f"{kind}_mean"])
        assert t["difference"] == pytest.approx(expected, abs=1e-12)
        assert t["ci_low"] <= t["difference"] <= t["ci_high"]
        assert t["verdict"] == words
        if words == HOLDS:
            assert t["ci_low"] > 0 and t["p_value"] < 0.05
        elif words == REVERSED:
            assert t["ci_high"] < 0 and t["p_value"] < 0.05


def test_the_difference_interval_of_a_known_case_is_its_bootstrap_range():
    # SMMOTIL final scores 10..13, SCOTIL 0..3: every resampled difference is 10 + a − b with
    # a, b means of 4 draws from {0, 1, 2, 3}, so the interval lies in [7, 13] around 10.
    t = _summary(_late, _flat)["settings"]["pendulum-length"]["smmotil_minus_scotil"]
    assert t["difference"] == 10.0
    assert 7.0 <= t["ci_low"] < 10.0 < t["ci_high"] <= 13.0
    assert t["ci_high"] - 10.0 == pytest.approx(10.0 - t["ci_low"], abs=0.3)  # symmetric case


def test_the_verdict_table_shows_each_score_the_difference_and_its_words():
    summary = _summary(_late, _flat)
    entry = summary["settings"]["pendulum-length"]
    lines = stats.format_verdict(summary).splitlines()
    assert lines[0].split() == ["setting", "run", "final", "mean", "std", "norm.",
                                "whole-run", "mean", "std"]
    assert lines[1].split() == ["pendulum-length", "scotil", "1.5", "1.1", "1.5", "1.1"]
    assert lines[2].split() == ["pendulum-length", "smmotil", "11.5", "1.1", "-62.8", "0.4"]
    f, w = entry["smmotil_minus_scotil"], entry["smmotil_minus_scotil_whole_run"]
    assert lines[3] == (f"{'pendulum-length':17s} SMMOTIL−SCOTIL, final: +10.0 "
                        f"[{f['ci_low']:+.1f}, {f['ci_high']:+.1f}] -> {HOLDS}")
    assert lines[4] == (f"{'pendulum-length':17s} SMMOTIL−SCOTIL, whole run: -64.3 "
                        f"[{w['ci_low']:+.1f}, {w['ci_high']:+.1f}] -> {REVERSED}")
    assert lines[5].startswith(f"{'pendulum-length':17s} seed spread SCOTIL/SMMOTIL: 1.00 [")
    # SMMOTIL's second half jumps from −100 to 10 + s once: instability (110 + s) / 2
    assert lines[6].startswith(f"{'pendulum-length':17s} instability SCOTIL−SMMOTIL: -55.8 [")
    assert lines[6].endswith("-> SMMOTIL more variable (paper's claim reversed)")
    assert len(lines) == 7


def test_the_variance_claim_on_runs_of_known_spread_and_jumps():
    rng = np.random.default_rng(0)
    seeds = list(range(8))
    config = SimpleNamespace(episodes=40, final_window=10, moving_window=5,
                             bootstrap_samples=2000, confidence=0.95)
    wide = [_run(rng.normal(0, 50) + 30 * (-1.0) ** np.arange(40)) for _ in seeds]
    tight = [_run(rng.normal(0, 5) + np.zeros(40)) for _ in seeds]
    for scotil, smmotil, words in ((wide, tight, "SCOTIL more variable (paper's claim holds)"),
                                   (tight, wide, "SMMOTIL more variable (paper's claim reversed)")):
        panels = {"p": {"env": "Pendulum", "runs": {"scotil": scotil, "smmotil": smmotil}}}
        claim = stats.summarize(panels, seeds, config)["settings"]["p"]["variance_claim"]
        spread = claim["spread_ratio_scotil_over_smmotil"]
        finals = {k: [np.mean(r["return"][-10:]) for r in runs]
                  for k, runs in (("scotil", scotil), ("smmotil", smmotil))}
        assert spread["ratio"] == pytest.approx(np.std(finals["scotil"], ddof=1)
                                                / np.std(finals["smmotil"], ddof=1), rel=1e-12)
        assert spread["verdict"] == words
        jumps = claim["instability_scotil_minus_smmotil"]
        assert sorted([jumps["scotil_mean"], jumps["smmotil_mean"]]) == [0.0, pytest.approx(60.0)]
        assert jumps["difference"] == pytest.approx(jumps["scotil_mean"] - jumps["smmotil_mean"])
        assert jumps["verdict"] == words


def test_no_variance_claim_from_one_seed_or_fewer_than_four_episodes():
    one = stats.summarize({"p": {"env": "Pendulum", "runs": {"scotil": [_flat(0)],
                                                             "smmotil": [_late(0)]}}}, [0], CONFIG)
    assert "variance_claim" not in one["settings"]["p"]
    assert "smmotil_minus_scotil" in one["settings"]["p"]
    short = SimpleNamespace(**{**vars(CONFIG), "episodes": 3, "final_window": 1})
    runs = {"scotil": [_run([float(s)] * 3) for s in SEEDS],
            "smmotil": [_run([float(s)] * 3) for s in SEEDS]}
    out = stats.summarize({"p": {"env": "Pendulum", "runs": runs}}, SEEDS, short)
    assert "variance_claim" not in out["settings"]["p"]


def test_the_normalised_score_maps_random_to_0_and_the_better_true_reward_run_to_1():
    def const(v):
        return lambda s: _run([float(v)] * 6)

    extra = {"random": [_run([10.0] * 6) for _ in SEEDS],
             "true_reward": [_run([110.0] * 6) for _ in SEEDS],
             "true_reward_matched": [_run([160.0] * 6) for _ in SEEDS]}
    summary = _summary(const(85.0), const(35.0), extra=extra)
    entry = summary["settings"]["pendulum-length"]
    assert entry["normaliser"] == "true_reward_matched"
    norm = {m: s["normalised_score"] for m, s in entry["methods"].items()}
    assert norm == pytest.approx({"scotil": 25 / 150, "smmotil": 75 / 150, "random": 0.0,
                                  "true_reward": 100 / 150, "true_reward_matched": 1.0})
    assert entry["methods"]["random"]["mean_imitation_reward_per_step"] is None
    row = next(line for line in stats.format_verdict(summary).splitlines()
               if line.split()[1:2] == ["smmotil"])
    assert row.split()[4] == "0.50"
    extra["true_reward"] = [_run([200.0] * 6) for _ in SEEDS]
    assert _summary(const(85.0), const(35.0), extra=extra)["settings"]["pendulum-length"][
        "normaliser"] == "true_reward"


def test_a_summary_without_both_methods_has_no_difference():
    runs = {"random": [_flat(s) for s in SEEDS]}
    entry = stats.summarize({"p": {"env": "Pendulum", "runs": runs}}, SEEDS, CONFIG)["settings"]["p"]
    assert set(entry) == {"env", "methods"}
    assert stats.format_verdict({"settings": {"p": entry}}).count("\n") == 1


def test_the_summary_is_the_same_for_the_same_runs():
    noisy = lambda s: _run(np.random.default_rng(s).normal(0.0, 1.0, 6))  # noqa: E731
    assert _summary(noisy, _flat) == _summary(noisy, _flat)
    assert _summary(noisy, _flat)["settings"]["pendulum-length"]["smmotil_minus_scotil"][
        "ci_low"] != _summary(noisy, _flat, config=SimpleNamespace(
            **{**vars(CONFIG), "bootstrap_samples": 4001}))["settings"]["pendulum-length"][
        "smmotil_minus_scotil"]["ci_low"]


def test_format_experts_lists_each_expert_with_its_numbers():
    meta = ({"params": {"length": 0.5}, "eval_return_mean": -150.25, "demo_return": -149.0,
             "demo_length": 200, "seconds": 12.34},)
    lines = stats.format_experts({"pendulum-length": SimpleNamespace(meta=meta)}).splitlines()
    assert len(lines) == 2 and lines[0].split()[0] == "setting"
    assert lines[1].split()[-4:] == ["-150.2", "-149.0", "200", "12.3"]
    assert lines[1].startswith("pendulum-length  {'length': 0.5}")


# ---------------------------------------------------------------------------------------
# The sensitivity study's cells
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("smm, sco, words", [
    ([10.0, 11.0, 12.0, 13.0], [0.0, 1.0, 2.0, 3.0], HOLDS),
    ([0.0, 1.0, 2.0, 3.0], [10.0, 11.0, 12.0, 13.0], REVERSED),
    ([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0], NONE),
])
def test_a_study_cell_is_smmotil_minus_scotil_with_its_verdict(smm, sco, words):
    cell = stats.study_cell(sco, smm, CONFIG, np.random.default_rng(0))
    assert cell["difference"] == np.mean(smm) - np.mean(sco)
    assert (cell["smmotil_mean"], cell["scotil_mean"]) == (np.mean(smm), np.mean(sco))
    assert cell["ci_low"] <= cell["difference"] <= cell["ci_high"]
    assert cell["verdict"] == words


def test_mark_holm_corrects_over_the_whole_table_and_counts_the_chance_cells():
    cells = {"a": {"x": {"p_value": 0.001}, "y": {"p_value": 0.03}},
             "b": {"x": {"p_value": 0.012}, "z": {"p_value": 0.5}}}
    assert stats.mark_holm(cells, 0.05) == (4, pytest.approx(0.2))
    marks = {(g, c): v["holm_significant"] for g, p in cells.items() for c, v in p.items()}
    # sorted 0.001 <= 0.0125, 0.012 <= 0.0167, 0.03 > 0.025: stop
    assert marks == {("a", "x"): True, ("b", "x"): True, ("a", "y"): False, ("b", "z"): False}


def test_the_sensitivity_table_has_a_row_per_cell_with_its_numbers_and_words():
    rng = np.random.default_rng(0)
    cells = {"pendulum-length": {
        "default": stats.study_cell([0.0, 1.0, 2.0, 3.0], [10.0, 11.0, 12.0, 13.0], CONFIG, rng),
        "beta=5": stats.study_cell([10.0, 11.0, 12.0, 13.0], [0.0, 1.0, 2.0, 3.0], CONFIG, rng)}}
    n, chance = stats.mark_holm(cells, 0.05)
    study = {"cells": cells, "n_cells": n, "confidence": 0.95, "expected_by_chance": chance}
    lines = stats.format_sensitivity(study).splitlines()
    assert lines[0].startswith("| panel | choice | SMMOTIL − SCOTIL |") and lines[1].startswith("|---")
    d = cells["pendulum-length"]["default"]
    assert lines[2] == (f"| pendulum-length | default | +10.0 | [{d['ci_low']:+.1f}, "
                        f"{d['ci_high']:+.1f}] | {HOLDS} | {'yes' if d['holm_significant'] else 'no'} |")
    assert lines[3].startswith("| pendulum-length | beta=5 | -10.0 | [") and REVERSED in lines[3]
    assert lines[-1] == "2 cells at 95%: chance alone makes about 0.1 of them significant."
    no_count = stats.format_sensitivity({"cells": {"p": {"c": {**d, "holm_significant": False}}}})
    assert no_count.splitlines()[-1].endswith("| no |") and len(no_count.splitlines()) == 3


# ---------------------------------------------------------------------------------------
# Edges that the mutation run showed unguarded
# ---------------------------------------------------------------------------------------
def test_instability_of_exactly_four_episodes_uses_the_last_two():
    assert stats.instability([0.0, 0.0, 1.0, 3.0]) == 2.0


def test_welch_statistic_from_the_smallest_groups_and_either_group_more_variable():
    scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's Welch test is the oracle")
    for a, b in (([1.0, 3.0], [0.0, 0.5, 2.0]), ([0.0, 0.1, 0.2], [5.0, 9.0, 1.0, 7.0])):
        ours = stats.bootstrap_difference(a, b, 10, 0.95, np.random.default_rng(1))
        theirs = scipy_stats.ttest_ind(a, b, equal_var=False)
        assert ours["welch_t"] == pytest.approx(theirs.statistic, rel=1e-12)
        assert ours["welch_df"] == pytest.approx(theirs.df, rel=1e-12)


def test_groups_without_spread_have_no_welch_statistic_and_raise_no_warning():
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = stats.bootstrap_difference([1.0, 1.0], [2.0, 2.0], 50, 0.9, np.random.default_rng(0))
        one = stats.bootstrap_difference([3.0], [1.0, 2.0], 50, 0.9, np.random.default_rng(0))
        both = stats.spread_ratio([2.0, 2.0], [5.0, 5.0], 100, 0.9, np.random.default_rng(0))
        inf = stats.spread_ratio([0.0, 1.0, 2.0], [5.0, 5.0], 100, 0.9, np.random.default_rng(0))
    assert out["difference"] == -1.0 and np.isnan(out["welch_t"]) and np.isnan(out["welch_df"])
    assert np.isnan(one["welch_t"])
    assert both["ratio"] != both["ratio"] and (both["ci_low"], both["ci_high"]) == (1.0, 1.0)
    assert inf["ratio"] == np.inf


def test_spread_ratio_interval_is_the_order_statistics_of_the_resampled_ratios():
    a, b = np.array([0.0, 1.0, 5.0, 2.0]), np.array([1.0, 1.5, 0.0])
    out = stats.spread_ratio(a, b, 3000, 0.9, np.random.default_rng(4))
    rng = np.random.default_rng(4)  # the same draws, in the same order
    sa = a[rng.integers(4, size=(3000, 4))].std(axis=1, ddof=1)
    sb = b[rng.integers(3, size=(3000, 3))].std(axis=1, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(np.isnan(sa / sb), 1.0, sa / sb)
    assert (out["ci_low"], out["ci_high"]) == tuple(np.quantile(ratios, [0.05, 0.95],
                                                                method="inverted_cdf"))


def test_holm_defaults_to_a_five_percent_family_and_returns_bools():
    assert stats.holm([0.04]) == [True] and stats.holm([0.06]) == [False]
    assert stats.holm([0.0, 1.0]) == [True, False]
    assert all(type(x) is bool for x in stats.holm([0.01, 0.9]))


def test_mark_holm_uses_the_level_it_is_given():
    cells = {"a": {"x": {"p_value": 0.08}}}
    assert stats.mark_holm(cells, 0.1) == (1, pytest.approx(0.1))
    assert cells["a"]["x"]["holm_significant"] is True


def test_summary_lists_its_seeds_and_scores_and_skips_empty_run_lists():
    runs = {"random": [], "scotil": [_flat(s) for s in SEEDS]}
    out = stats.summarize({"p": {"env": "Pendulum", "runs": runs}}, SEEDS, CONFIG)
    assert out["seeds"] == SEEDS and out["scores"] == stats.SCORES
    assert list(out["settings"]["p"]["methods"]) == ["scotil"]
    only = stats.summarize({"p": {"env": "Pendulum", "runs": {"smmotil": runs["scotil"]}}},
                           SEEDS, CONFIG)["settings"]["p"]
    assert "smmotil_minus_scotil" not in only and "variance_claim" not in only


def test_two_seeds_of_four_episodes_are_enough_for_the_variance_claim():
    config = SimpleNamespace(**{**vars(CONFIG), "episodes": 4, "final_window": 2})
    runs = {"scotil": [_run([0.0, 1.0, 0.0, float(s)]) for s in (0, 5)],
            "smmotil": [_run([0.0, 1.0, 2.0, float(s)]) for s in (0, 1)]}
    entry = stats.summarize({"p": {"env": "Pendulum", "runs": runs}}, [0, 1], config)["settings"]["p"]
    assert "variance_claim" in entry


def test_the_variance_verdicts_read_their_own_neutral_values():
    # SCOTIL's spread 1.5 times SMMOTIL's on every resample; its jumps 0.5 larger
    base = np.linspace(-1.0, 1.0, 40)
    config = SimpleNamespace(episodes=6, final_window=2, moving_window=2, bootstrap_samples=500,
                             confidence=0.95)
    smm = [_run([0.0, 0.0, 0.0, 0.0, x, x]) for x in base]
    sco = [_run([0.0, 0.0, 0.0, 0.0, 1.5 * x, 1.5 * x + 1.0]) for x in base]
    claim = stats.summarize({"p": {"env": "Pendulum", "runs": {"scotil": sco, "smmotil": smm}}},
                            list(range(40)), config)["settings"]["p"]["variance_claim"]
    spread, jumps = claim["spread_ratio_scotil_over_smmotil"], claim["instability_scotil_minus_smmotil"]
    assert 1.0 < spread["ci_low"] and spread["ci_high"] < 2.0
    assert spread["verdict"] == "SCOTIL more variable (paper's claim holds)"
    assert 0.0 < jumps["ci_low"] and jumps["ci_high"] < 1.0
    assert jumps["verdict"] == "SCOTIL more variable (paper's claim holds)"


def test_the_experts_table_header_names_each_column():
    header = stats.format_experts({}).split("\n")[0]
    assert header.split() == ["setting", "parameters", "eval", "return", "demo", "return",
                              "demo", "length", "train", "s"]
