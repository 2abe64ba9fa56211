"""Tests of experiment/stats.py: each statistic against a hand computation or SciPy, and the
verdict end to end, from hand-made runs with a known answer to the words of its table."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from experiment import stats

R = np.random.default_rng
SEEDS, P, X = [0, 1, 2, 3], "pendulum-length", [1.0, 3.0, 5.0, 7.0, 9.0]
A, B = (lambda g: (g.normal(3.0, 2.0, 9), g.normal(1.0, 1.0, 7)))(R(7))  # per-seed scores
C, D = (lambda g: (g.normal(0.0, 3.0, 30), g.normal(5.0, 1.0, 25)))(R(5))
HOLDS, REVERSED, NONE = ("SMMOTIL above SCOTIL (paper's claim holds)",
                         "SCOTIL above SMMOTIL (paper's claim reversed)",
                         "no significant difference (claim not supported)")
MORE, LESS = ("SCOTIL more variable (paper's claim holds)",
              "SMMOTIL more variable (paper's claim reversed)")
CONFIG = SimpleNamespace(episodes=6, final_window=2, moving_window=2, bootstrap_samples=4000,
                         confidence=0.95)
_config = lambda **changes: SimpleNamespace(**{**vars(CONFIG), **changes})  # noqa: E731
VARIANCE = ("spread_ratio_scotil_over_smmotil", "instability_scotil_minus_smmotil")


def _run(returns):
    r = np.asarray(returns, dtype=float)
    return {"return": r, "length": np.full(len(r), 10), "imitation_return": np.full(len(r), 5.0)}


_late = lambda s: _run([-100.0] * 4 + [10.0 + s] * 2)  # noqa: E731  ends above _flat, slowly
_flat = lambda s: _run([float(s)] * 6)  # noqa: E731


def _pair(smmotil, scotil, **extra):
    return {"scotil": [scotil(s) for s in SEEDS], "smmotil": [smmotil(s) for s in SEEDS], **extra}


def _summary(runs, seeds=SEEDS, config=CONFIG):
    return stats.summarize({P: {"env": "Pendulum", "runs": runs}}, seeds, config)


_entry = lambda *args, **kwargs: _summary(*args, **kwargs)["settings"][P]  # noqa: E731


@pytest.mark.parametrize("statistic, returns, expected", [
    (lambda x: stats.moving_average(x, 3), X, [1.0, 2.0, 3.0, 5.0, 7.0]),  # trailing mean
    (lambda x: stats.moving_average(x, 1), X, X),
    (lambda x: stats.moving_average(x, 10), X, np.cumsum(X) / np.arange(1, 6)),  # so far
    (stats.instability, [0.0, 0.0, 1.0, 3.0, 2.0], 1.5),  # mean |change| in the second half
    (stats.instability, [0.0, 0.0, 1.0, 3.0], 2.0),       # four episodes: the last two
    (stats.instability, [0.0, 100.0, 5.0, 5.0, 5.0, 6.0], 0.5),  # not the learning jump
    (stats.instability, np.full(8, 3.0), 0.0),
    (stats.instability, np.r_[np.linspace(-1000, 0, 50), 10 * (-1.0) ** np.arange(50)], 20.0),
])
def test_the_moving_average_and_the_instability_of_one_run(statistic, returns, expected):
    assert np.allclose(statistic(returns), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("call, error, shown", [
    (lambda: stats.moving_average([1.0, 2.0], 0), ValueError, r"\bwindow\b.*got 0"),
    (lambda: stats.moving_average([1.0, 2.0], 2.0), TypeError, r"\bwindow\b.*2\.0"),
    (lambda: stats.instability([1.0, 2.0, 3.0]), ValueError, r"\breturns\b.*\(3,\)"),
    (lambda: stats.instability(np.ones((4, 2))), ValueError, r"\breturns\b.*\(4, 2\)"),
    (lambda: stats.spread_ratio([1.0], [1.0, 2.0], 9, 0.9, R(0)), ValueError, r"ratio\b.*1 and 2"),
    (lambda: stats.holm([0.1, 1.5]), ValueError, r"\bp_values\b.*1\.5"),
    (lambda: stats.holm([-0.1]), ValueError, r"\bp_values\b.*-0\.1"),
    (lambda: stats.holm([np.nan]), ValueError, r"\bp_values\b.*nan"),
    (lambda: stats.holm([[0.1, 0.2]]), ValueError, r"\bp_values\b.*\[\[0\.1, 0\.2\]\]"),
])
def test_bad_input_is_refused_naming_the_argument_and_the_value(call, error, shown):
    with pytest.raises(error, match=shown):
        call()


@pytest.mark.parametrize("ours, data, statistic, level, sd, key, point", [  # sd: delta method
    (stats.bootstrap_difference, (A, B), lambda x, y, axis: x.mean(axis) - y.mean(axis), 0.95,
     np.sqrt(A.var() / 9 + B.var() / 7), "difference", A.mean() - B.mean()),
    (stats.bootstrap_mean, (A,), lambda x, axis: x.mean(axis), 0.9, np.sqrt(A.var() / 9),
     "mean", A.mean()),
    (stats.spread_ratio, (C, D), lambda x, y, axis: x.std(axis, ddof=1) / y.std(axis, ddof=1),
     0.95, 3.0 * np.sqrt(0.5 / 30 + 0.5 / 25), "ratio", C.std(ddof=1) / D.std(ddof=1)),
], ids=["difference", "mean", "spread ratio"])
def test_the_bootstrap_intervals_match_scipys(ours, data, statistic, level, sd, key, point):
    scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's bootstrap is the oracle")
    out = ours(*data, 20000, level, R(1))
    theirs = scipy_stats.bootstrap(data, statistic, n_resamples=20000, confidence_level=level,
                                   method="percentile", paired=False, vectorized=True,
                                   random_state=R(2)).confidence_interval
    tol = 5 * np.sqrt(2) * 0.019 * sd  # 5 Monte Carlo sds of the gap of two 2.5 % quantiles
    assert (out["ci_low"], out["ci_high"], out[key]) == (pytest.approx(theirs.low, abs=tol),
                                                         pytest.approx(theirs.high, abs=tol),
                                                         pytest.approx(point, rel=1e-12))


@pytest.mark.parametrize("a, b, t, df", [
    # a: mean 1, s²/n = 2/2 = 1; b: mean 0, s²/n = 12/3 = 4: t = 1/√5, df = 5²/(1²/1 + 4²/2)
    ([0.0, 2.0], [-2.0, -2.0, 4.0], 1 / np.sqrt(5), 25 / 9),
    (A, B, None, None), ([1.0, 3.0], [0.0, 0.5, 2.0], None, None),  # None: SciPy's
    ([0.0, 0.1, 0.2], [5.0, 9.0, 1.0, 7.0], None, None),
])
def test_the_welch_statistic_and_degrees_of_freedom(a, b, t, df):
    if t is None:
        scipy_stats = pytest.importorskip("scipy.stats", reason="SciPy's Welch test is the oracle")
        oracle = scipy_stats.ttest_ind(a, b, equal_var=False)
        t, df = oracle.statistic, oracle.df
    out = stats.bootstrap_difference(a, b, 10, 0.95, R(1))
    assert (out["welch_t"], out["welch_df"]) == (pytest.approx(t, rel=1e-12),
                                                 pytest.approx(df, rel=1e-12))


def test_the_p_value_is_the_percentile_p_with_plus_one_below_1_minus_level_iff_0_is_out():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.5, 3.5])
    out = stats.bootstrap_difference(a, b, 5000, 0.95, R(3))
    rng = R(3)  # the same draws, in the same order: each group resampled on its own
    diffs = a[rng.integers(3, size=(5000, 3))].mean(1) - b[rng.integers(3, size=(5000, 3))].mean(1)
    side = min(np.sum(diffs <= 0), np.sum(diffs >= 0))
    assert out["p_value"] == pytest.approx(2 * (side + 1) / 5001, abs=1e-15)
    assert (out["ci_low"], out["ci_high"]) == tuple(np.quantile(diffs, [0.025, 0.975]))
    far = stats.bootstrap_difference([10.0, 11.0, 12.0], [0.0, 1.0, 0.5], 999, 0.95, R(0))
    assert far["p_value"] == pytest.approx(2 / 1000)  # no resample at or below 0
    assert stats.bootstrap_difference([1.0, 1.0], [1.0, 1.0], 99, 0.95, R(0))["p_value"] == 1.0
    rng = R(0)
    for shift in np.linspace(0.0, 2.0, 21):
        out = stats.bootstrap_difference(rng.normal(shift, 1.0, 8), rng.normal(0.0, 1.0, 8),
                                         2000, 0.9, R(1))
        assert (out["ci_low"] > 0 or out["ci_high"] < 0) == (out["p_value"] < 0.1), (shift, out)


def test_spread_ratio_is_the_ratio_of_sample_stds_with_order_statistic_bounds():
    assert [stats.spread_ratio(a, [0.0, 1.0, 2.0], 10, 0.9, R(0))["ratio"] for a in (
        [0.0, 2.0, 4.0], [0.0, 3.0])] == [2.0, pytest.approx(np.sqrt(4.5))]  # ddof 1 in both
    a, b = np.array([0.0, 1.0, 5.0, 2.0]), np.array([1.0, 1.5, 0.0])
    out = stats.spread_ratio(a, b, 3000, 0.9, R(4))
    rng = R(4)  # the same draws, in the same order
    sa = a[rng.integers(4, size=(3000, 4))].std(axis=1, ddof=1)
    sb = b[rng.integers(3, size=(3000, 3))].std(axis=1, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(np.isnan(sa / sb), 1.0, sa / sb)
    assert (out["ci_low"], out["ci_high"]) == tuple(np.quantile(ratios, [0.05, 0.95],
                                                                method="inverted_cdf"))


def test_groups_without_spread_have_no_welch_statistic_and_a_ratio_of_one_or_inf_silently():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        flat = stats.bootstrap_difference([1.0, 1.0], [2.0, 2.0], 50, 0.9, R(0))
        one = stats.bootstrap_difference([3.0], [1.0, 2.0], 50, 0.9, R(0))
        both = stats.spread_ratio([2.0, 2.0], [5.0, 5.0], 100, 0.9, R(0))
        inf = stats.spread_ratio([0.0, 1.0, 2.0], [5.0, 5.0], 100, 0.9, R(0))
    assert (flat["difference"], one["difference"]) == (-1.0, 1.5)
    assert all(np.isnan(x[k]) for x in (flat, one) for k in ("welch_t", "welch_df"))
    assert np.isnan(both["ratio"]) and (both["ci_low"], both["ci_high"]) == (1.0, 1.0)
    assert inf["ratio"] == np.inf and inf["ci_high"] == np.inf


@pytest.mark.parametrize("p, alpha, expected", [
    ([0.01, 0.04, 0.03, 0.005], 0.05, [True, False, False, True]),  # 0.03 > 0.05 / 2
    ([0.001, 0.03, 0.031], 0.05, [True, False, False]),  # stops at 0.03: 0.031 <= 0.05 too late
    ([0.025, 0.05], 0.05, [True, True]), ([0.026, 0.01], 0.05, [True, True]),  # <=; any order
    ([0.2, 0.3], 0.05, [False, False]), ([], 0.05, []),
    ([0.03, 0.03, 0.03], 0.1, [True, True, True]),        # ties: 0.03 <= 0.1 / 3
    ([0.04], None, [True]), ([0.06], None, [False]), ([0.0, 1.0], None, [True, False]),
])  # alpha None: the default family level, 5 %
def test_holm_on_hand_computed_cases(p, alpha, expected):
    out = stats.holm(p) if alpha is None else stats.holm(p, alpha)
    assert out == expected and all(type(x) is bool for x in out)


@pytest.mark.parametrize("low, high, neutral, words", [  # neutral None: claim_verdict
    (0.1, 2.0, None, HOLDS), (-2.0, -0.1, None, REVERSED), (-1.0, 1.0, None, NONE),
    (0.0, 1.0, None, NONE), (-1.0, 0.0, None, NONE),
    (1.1, 3.0, 1.0, MORE), (0.2, 0.9, 1.0, LESS), (1.0, 2.0, 1.0, NONE), (0.5, 1.0, 1.0, NONE),
    (0.1, 2.0, 0.0, MORE), (-2.0, -0.1, 0.0, LESS), (0.5, 0.9, 0.0, MORE),
])
def test_the_verdict_words_read_the_interval_against_its_neutral_value(low, high, neutral, words):
    assert (stats.claim_verdict({"ci_low": low, "ci_high": high}) if neutral is None
            else stats.variance_verdict(low, high, neutral)) == words


def test_summary_scores_are_the_final_window_and_whole_run_means():
    entry = _entry(_pair(_late, _flat))
    smm, sco = entry["methods"]["smmotil"], entry["methods"]["scotil"]
    final, whole = [10.0 + s for s in SEEDS], [(-400.0 + 2 * (10.0 + s)) / 6 for s in SEEDS]
    assert smm["final_per_seed"] == final and smm["whole_run_per_seed"] == pytest.approx(whole)
    assert (smm["final_mean"], smm["final_std"], smm["whole_run_mean"], smm["whole_run_std"]) == (
        np.mean(final), np.std(final), pytest.approx(np.mean(whole)), pytest.approx(np.std(whole)))
    assert sco["final_per_seed"] == sco["whole_run_per_seed"] == [0.0, 1.0, 2.0, 3.0]
    assert smm["n_seeds"] == 4 and smm["mean_imitation_reward_per_step"] == 0.5
    assert sco["curve_mean"] == [1.5] * 6 and sco["curve_std"] == [np.std(SEEDS)] * 6
    assert smm["curve_mean"][:4] == [-100.0] * 4 and smm["curve_mean"][4] == pytest.approx(-44.25)


@pytest.mark.parametrize("smmotil, scotil, final, whole", [
    (_late, _flat, HOLDS, REVERSED), (_flat, _late, REVERSED, HOLDS),  # ends higher, slowly
    (lambda s: _run([50.0 + s] * 6), _flat, HOLDS, HOLDS),             # clearly above
    (_flat, lambda s: _run([50.0 + s] * 6), REVERSED, REVERSED),       # clearly below
    (_flat, _flat, NONE, NONE),
])
def test_the_verdict_reads_the_sign_of_smmotil_minus_scotil(smmotil, scotil, final, whole):
    entry = _entry(_pair(smmotil, scotil))
    for key, words, kind in (("smmotil_minus_scotil", final, "final"),
                             ("smmotil_minus_scotil_whole_run", whole, "whole_run")):
        t, m = entry[key], entry["methods"]
        assert t["difference"] == pytest.approx(m["smmotil"][f"{kind}_mean"]
                                                - m["scotil"][f"{kind}_mean"], abs=1e-12)
        assert t["ci_low"] <= t["difference"] <= t["ci_high"] and t["verdict"] == words
        if words != NONE:
            assert t["p_value"] < 0.05 and (t["ci_low"] > 0 if words == HOLDS else t["ci_high"] < 0)


def test_the_verdict_table_shows_each_score_the_difference_its_interval_and_its_words():
    summary = _summary(_pair(_late, _flat))
    f, w = (summary["settings"][P][k] for k in ("smmotil_minus_scotil",
                                                 "smmotil_minus_scotil_whole_run"))
    # final scores 10..13 against 0..3: each resampled difference is within [7, 13]
    assert f["difference"] == 10.0 and 7.0 <= f["ci_low"] < 10.0 < f["ci_high"] <= 13.0
    assert f["ci_high"] - 10.0 == pytest.approx(10.0 - f["ci_low"], abs=0.3)  # symmetric case
    lines = stats.format_verdict(summary).splitlines()
    assert [line.split() for line in lines[:3]] == [
        ["setting", "run", "final", "mean", "std", "norm.", "whole-run", "mean", "std"],
        [P, "scotil", "1.5", "1.1", "1.5", "1.1"], [P, "smmotil", "11.5", "1.1", "-62.8", "0.4"]]
    assert lines[3:5] == [f"{P:17s} SMMOTIL−SCOTIL, final: +10.0 [{f['ci_low']:+.1f}, "
                          f"{f['ci_high']:+.1f}] -> {HOLDS}",
                          f"{P:17s} SMMOTIL−SCOTIL, whole run: -64.3 [{w['ci_low']:+.1f}, "
                          f"{w['ci_high']:+.1f}] -> {REVERSED}"]
    assert lines[5].startswith(f"{P:17s} seed spread SCOTIL/SMMOTIL: 1.00 [")
    # SMMOTIL's second half jumps from −100 to 10 + s once: instability (110 + s) / 2
    assert lines[6].startswith(f"{P:17s} instability SCOTIL−SMMOTIL: -55.8 [")
    assert lines[6].endswith(f"-> {LESS}") and len(lines) == 7


def test_the_variance_claim_on_runs_of_known_spread_and_jumps():
    rng, base = R(0), np.linspace(-1.0, 1.0, 40)
    wide = [_run(rng.normal(0, 50) + 30 * (-1.0) ** np.arange(40)) for _ in range(8)]  # jumps 60
    tight = [_run(rng.normal(0, 5) + np.zeros(40)) for _ in range(8)]                  # jumps 0
    long = _config(episodes=40, final_window=10, moving_window=5, bootstrap_samples=2000)
    # SCOTIL's spread 1.5 times SMMOTIL's in every resample, its jumps 0.5 to 1 larger: the
    # intervals lie in (1, 2) and (0, 1), so each verdict must read its own neutral value
    near = ([_run([0.0] * 4 + [1.5 * x, 1.5 * x + 1.0]) for x in base],
            [_run([0.0] * 4 + [x, x]) for x in base], _config(bootstrap_samples=500))
    for scotil, smmotil, config, words in ((wide, tight, long, MORE), (tight, wide, long, LESS),
                                           (*near, MORE)):
        claim = _entry({"scotil": scotil, "smmotil": smmotil}, list(range(len(scotil))),
                       config)["variance_claim"]
        spread, jumps = (claim[k] for k in VARIANCE)
        finals = [[np.mean(r["return"][-config.final_window:]) for r in runs]
                  for runs in (scotil, smmotil)]
        assert spread["ratio"] == pytest.approx(np.std(finals[0], ddof=1)
                                                / np.std(finals[1], ddof=1), rel=1e-12)
        assert [jumps["scotil_mean"], jumps["smmotil_mean"]] == pytest.approx(
            [np.mean([stats.instability(r["return"]) for r in runs]) for runs in (scotil, smmotil)])
        assert jumps["difference"] == pytest.approx(jumps["scotil_mean"] - jumps["smmotil_mean"])
        assert spread["verdict"] == jumps["verdict"] == words


def test_the_normalised_score_maps_random_to_0_and_the_better_true_reward_run_to_1():
    const = lambda v: [_run([v] * 6)] * 4  # noqa: E731  (four seeds of one constant run)
    runs = {"scotil": const(35.0), "smmotil": const(85.0), "random": const(10.0),
            "true_reward": const(110.0), "true_reward_matched": const(160.0)}
    summary = _summary(runs)
    entry = summary["settings"][P]
    assert entry["normaliser"] == "true_reward_matched"
    assert {m: s["normalised_score"] for m, s in entry["methods"].items()} == pytest.approx(
        {"scotil": 25 / 150, "smmotil": 75 / 150, "random": 0.0, "true_reward": 100 / 150,
         "true_reward_matched": 1.0})
    assert [line.split()[4] for line in stats.format_verdict(summary).splitlines()[1:6]] == [
        "0.17", "0.50", "0.00", "0.67", "1.00"]
    assert entry["methods"]["random"]["mean_imitation_reward_per_step"] is None
    assert _entry({**runs, "true_reward": const(200.0)})["normaliser"] == "true_reward"


def test_a_summary_compares_both_methods_when_both_ran_and_their_variance_from_2_seeds_4_eps():
    out = _summary({"random": [], "scotil": [_flat(s) for s in SEEDS]})
    assert out["seeds"] == SEEDS and out["scores"] == stats.SCORES
    assert list(out["settings"][P]["methods"]) == ["scotil"]  # empty run lists are skipped
    entry = _entry({"random": [_flat(s) for s in SEEDS], "smmotil": [_flat(s) for s in SEEDS]})
    assert set(entry) == {"env", "methods"}  # no difference, no variance claim, no normaliser
    assert stats.format_verdict({"settings": {P: entry}}).count("\n") == 2
    one = _entry({"scotil": [_flat(0)], "smmotil": [_late(0)]}, [0])
    assert "variance_claim" not in one and "smmotil_minus_scotil" in one
    runs = {m: [_run([float(s)] * 3) for s in SEEDS] for m in ("scotil", "smmotil")}
    assert "variance_claim" not in _entry(runs, config=_config(episodes=3, final_window=1))
    runs = {"scotil": [_run([0.0, 1.0, 0.0, float(s)]) for s in (0, 5)],
            "smmotil": [_run([0.0, 1.0, 2.0, float(s)]) for s in (0, 1)]}
    assert "variance_claim" in _entry(runs, [0, 1], _config(episodes=4))


def test_the_summary_is_the_same_for_the_same_runs():
    noisy = lambda s: _run(R(s).normal(0.0, 1.0, 6))  # noqa: E731
    assert _summary(_pair(noisy, _flat)) == _summary(_pair(noisy, _flat))
    low = [_entry(_pair(noisy, _flat), SEEDS, c)["smmotil_minus_scotil"]["ci_low"]
           for c in (CONFIG, _config(bootstrap_samples=4001))]
    assert low[0] != low[1]  # the resamples follow the config


def test_format_experts_lists_each_expert_with_its_numbers_under_named_columns():
    meta = ({"params": {"length": 0.5}, "eval_return_mean": -150.25, "demo_return": -149.0,
             "demo_length": 200, "seconds": 12.34},)
    lines = stats.format_experts({P: SimpleNamespace(meta=meta)}).splitlines()
    assert lines[0].split() == ["setting", "parameters", "eval", "return", "demo", "return",
                                "demo", "length", "train", "s"]
    assert len(lines) == 2 and lines[1].split()[-4:] == ["-150.2", "-149.0", "200", "12.3"]
    assert lines[1].startswith("pendulum-length  {'length': 0.5}")


def test_mark_holm_corrects_over_the_whole_table_at_its_level_and_counts_the_chance_cells():
    cells = {"a": {"x": {"p_value": 0.001}, "y": {"p_value": 0.03}},
             "b": {"x": {"p_value": 0.012}, "z": {"p_value": 0.5}}}
    assert stats.mark_holm(cells, 0.05) == (4, pytest.approx(0.2))
    marks = {(g, c): v["holm_significant"] for g, p in cells.items() for c, v in p.items()}
    # sorted 0.001 <= 0.0125, 0.012 <= 0.0167, 0.03 > 0.025: stop
    assert marks == {("a", "x"): True, ("b", "x"): True, ("a", "y"): False, ("b", "z"): False}
    one = {"a": {"x": {"p_value": 0.08}}}  # significant at the level given, not at 5 %
    assert stats.mark_holm(one, 0.1) == (1, 0.1) and one["a"]["x"]["holm_significant"] is True


def test_a_study_cell_is_smmotil_minus_scotil_with_its_verdict_and_a_row_of_the_table():
    low, high, rng = [0.0, 1.0, 2.0, 3.0], [10.0, 11.0, 12.0, 13.0], R(0)
    cells = {P: {"default": stats.study_cell(low, high, CONFIG, rng),   # (scotil, smmotil)
                 "beta=5": stats.study_cell(high, low, CONFIG, rng),
                 "K=5": stats.study_cell(low, low, CONFIG, rng)}}
    for c, smm, sco in zip(cells[P].values(), (high, low, low), (low, high, low)):
        assert (c["smmotil_mean"], c["scotil_mean"]) == (np.mean(smm), np.mean(sco))
        assert c["ci_low"] <= c["difference"] == np.mean(smm) - np.mean(sco) <= c["ci_high"]
    n, chance = stats.mark_holm(cells, 0.1)
    study = {"cells": cells, "n_cells": n, "confidence": 0.9, "expected_by_chance": chance}
    lines = stats.format_sensitivity(study).splitlines()
    assert lines[0].startswith("| panel | choice | SMMOTIL − SCOTIL |") and lines[1][:4] == "|---"
    d = cells[P]["default"]
    assert lines[2] == (f"| {P} | default | +10.0 | [{d['ci_low']:+.1f}, {d['ci_high']:+.1f}] "
                        f"| {HOLDS} | yes |")
    assert lines[3].startswith(f"| {P} | beta=5 | -10.0 | [") and REVERSED in lines[3]
    assert lines[4].startswith(f"| {P} | K=5 | +0.0 | [") and lines[4].endswith(f"{NONE} | no |")
    assert lines[-1] == "3 cells at 90%: chance alone makes about 0.3 of them significant."
    no_count = stats.format_sensitivity({"cells": {"p": {"c": {**d, "holm_significant": False}}}})
    assert no_count.splitlines()[-1].endswith("| no |") and len(no_count.splitlines()) == 3
