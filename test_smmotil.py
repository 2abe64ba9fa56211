"""Tests of smmotil.py's public functions: every identity of the paper, checked by a number.

Graded tests are named for the equation or section whose values, identities and oracles they check
(``test_eq5_...``: Eq. (5), ``test_sec3_3_...``: Sec. 3.3; a test named for two counts in both). This
file's own input rules (bounds, tolerances, messages, argument names) are tested as ``test_rule_...``.
Needs numpy and pytest; the POT and SciPy oracles skip, with their reason, when absent.

Grading a copy (any file name), from the folder of this file or any other:
    python test_smmotil.py [--rules] [--timeout S] path/to/student_smmotil.py [pytest options]
runs the graded tests (``--rules`` adds the rules), each stopped after S seconds (default 10; POSIX
only: SIGALRM), and ends with a table by equation, each failure with its reason, above pytest's tally.
``python -m pytest test_smmotil.py`` runs every test on the local smmotil.py (``SMMOTIL_UNDER_TEST=path``
on another file), without the table or the bound.
"""

import argparse
import importlib.util
import itertools
import os
import re
import signal
import sys
import traceback
import warnings

import numpy as np
import pytest


def _load():
    """The module under test (the file SMMOTIL_UNDER_TEST names, or the local smmotil.py) and None,
    or None and one line saying why it did not import: the file, the line and the error."""
    path = os.environ.get("SMMOTIL_UNDER_TEST")
    try:
        if not path:
            import smmotil
            return smmotil, None
        spec = importlib.util.spec_from_file_location("smmotil", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules["smmotil"] = module
        spec.loader.exec_module(module)
        return module, None
    except Exception as err:  # a syntax error, or any error at import: every test fails with it
        sys.modules.pop("smmotil", None)
        if isinstance(err, SyntaxError):
            return None, f"{err.filename}, line {err.lineno}: SyntaxError: {err.msg}"
        frames = [f for f in traceback.extract_tb(err.__traceback__) if path and f.filename == path]
        where = f"{frames[-1].filename}, line {frames[-1].lineno}" if frames else path or "smmotil.py"
        return None, f"{where}: {type(err).__name__}: {err}"


class _NotLoaded:
    """Stands for a file that did not import: each function a test asks of it fails, with the reason."""

    def __init__(self, why):
        self.why = why

    def __getattr__(self, name):
        raise ImportError(f"no {name}: the file under test did not import ({self.why})")


sm, LOAD_ERROR = _load()  # every test calls sm.<function>: a missing one fails there, naming it
sm = _NotLoaded(LOAD_ERROR) if sm is None else sm
_rng = np.random.default_rng


def _pot():
    return pytest.importorskip("ot", reason="POT (import ot) is the test-only oracle for sliced and 1D OT")


def _theta(rng, K, d):
    """K unit directions drawn here, so that tests not of sample_directions do not depend on it."""
    return (g := rng.standard_normal((K, d))) / np.linalg.norm(g, axis=1, keepdims=True)


def _bary(t, lam):
    """The barycentric cost Σ_j λ_j (t_j − Σ_i λ_i t_i)² over the last axis."""
    return ((t - (t @ lam)[..., None]) ** 2) @ lam


def _lp(values, atom_weights, cost):
    """Exact min over the full coupling polytope of Σ π · cost(tuple); values: 1D arrays."""
    linprog = pytest.importorskip("scipy.optimize", reason="scipy.optimize.linprog is the exact-LP oracle").linprog
    c = cost(np.stack(np.meshgrid(*values, indexing="ij"), axis=-1)).ravel()  # one variable per tuple
    index = np.indices([len(v) for v in values]).reshape(len(values), -1)  # (M, tuples)
    rows = [index[p] == i for p, v in enumerate(values) for i in range(len(v))]  # marginal p, atom i
    res = linprog(c, A_eq=np.array(rows, float), b_eq=np.concatenate(atom_weights), bounds=(0, None), method="highs")
    return res.fun if res.status == 0 else pytest.fail(f"linprog: {res.message}")


def _grid(u, xs, lam, part, cells):
    """Per-atom costs of u on a common quantile grid of ``cells`` cells (each F^-1 constant on a cell)."""
    ref = np.zeros(len(u))
    for cell in range(cells):
        q = (cell + 0.5) / cells
        t = np.argsort(u, kind="stable")[int(q * len(u))]
        tup = np.array([u[t]] + [np.sort(x)[int(q * len(x))] for x in xs])
        agent = lam[0] * (1 - lam[0]) * (tup[0] - lam[1:] @ tup[1:] / (1 - lam[0])) ** 2
        ref[t] += (_bary(tup, lam) if part == "tuple" else agent) / cells
    return ref


def _problem(seed, n=40, m=40, d=3, K=25):
    return (rng := _rng(seed)).normal(size=(n, d)), rng.normal(0.5, 1.5, size=(m, d)), _theta(rng, K, d)


def _smm_problem(seed, lengths, n=None, d=3, K=20):
    rng, n = _rng(seed), lengths[0] if n is None else n
    experts = [rng.normal(0.3 * p, 1.0 + 0.1 * p, size=(T, d)) for p, T in enumerate(lengths)]
    return rng.normal(size=(n, d)), experts, _theta(rng, K, d)


def _demos(seed=50, lengths=(40, 35, 40)):
    rng = _rng(seed)
    return [rng.normal(3.0 + p, 2.0, size=(T, 4)) for p, T in enumerate(lengths)]


# ---- Eq. (1): directions uniform on the sphere, the Monte Carlo SW2² ---------------------
def test_eq1_in_one_dimension_every_direction_is_plus_or_minus_one_each_about_half_the_time():
    theta = sm.sample_directions(400, 1, _rng(68))
    assert theta.shape == (400, 1) and np.array_equal(np.abs(theta), np.ones((400, 1)))
    assert 140 <= np.count_nonzero(theta > 0) <= 260  # Binomial(400, 1/2): 6 standard deviations
    assert np.abs(sm.sample_directions(1, 1, _rng(0))).tolist() == [[1.0]]  # the smallest sizes


@pytest.mark.parametrize("d", [3, 4])
def test_eq1_sample_directions_have_the_law_of_the_uniform_sphere(d):
    N = 20000
    theta = sm.sample_directions(N, d, _rng(69 + d))
    assert theta.shape == (N, d) and np.max(np.abs(np.linalg.norm(theta, axis=1) - 1.0)) <= 1e-15
    assert np.max(np.abs(theta.T @ theta / N - np.eye(d) / d)) <= 0.01  # E θθᵀ = I/d; sd ~ 0.002
    # E Σ_i θ_i^4 = 3 / (d + 2); signed axes give 1, normalised cube draws ~0.54 for d = 3; 5 s.e.
    s4 = np.sum(theta ** 4, axis=1)
    assert abs(s4.mean() - 3 / (d + 2)) <= 5 * s4.std() / np.sqrt(N)
    # Archimedes: on S^2 each coordinate is uniform on [-1, 1]; Kolmogorov-Smirnov P(√N D > 1.95) ~ 0.001
    for u in (np.sort(theta, axis=0).T + 1) / 2 if d == 3 else []:  # F(x) = (x + 1) / 2 at the sorted draws
        assert np.sqrt(N) * max(np.max(np.arange(1, N + 1) / N - u), np.max(u - np.arange(N) / N)) <= 1.95


@pytest.mark.parametrize("n, m", [(40, 40), (37, 61), (200, 1000), (23, 50)])
def test_eq1_eq5_sliced_w2_squared_and_the_sum_of_the_costs_equal_pot_sliced_distance_squared(n, m):
    ot = _pot()
    X, Y, theta = _problem(1, n, m)
    ref = ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2) ** 2
    c = sm.sliced_w2_costs(X, Y, theta)
    assert c.shape == (n,) and np.all(c >= 0) and abs(c.sum() - ref) <= 1e-10
    assert abs(sm.sliced_w2_squared(X, Y, theta) - ref) <= 1e-10


def test_eq1_sliced_w2_with_our_directions_estimates_what_pot_estimates_with_its_own():
    ot = _pot()
    L, rng = 4000, _rng(71)
    X, Y = rng.normal(size=(200, 3)), rng.normal(size=(200, 3)) * [3.0, 0.1, 0.1]  # anisotropic
    theta = sm.sample_directions(L, 3, rng)
    per_direction = sm.w2_1d_costs(theta @ X.T, theta @ Y.T).sum(axis=1)  # (L,) W2² along each θ
    ours = sm.sliced_w2_squared(X, Y, theta)
    assert abs(ours - per_direction.mean()) <= 1e-12
    theirs = ot.sliced_wasserstein_distance(X, Y, n_projections=L, p=2, seed=np.random.RandomState(72)) ** 2
    # two independent Monte Carlo estimates of the same SW2²: 5 standard errors of their difference
    assert abs(ours - theirs) <= 5 * np.sqrt(2 / L) * per_direction.std()


def test_eq1_eq5_d1_sliced_w2_equals_exact_1d_ot():
    rng = _rng(8)
    X, Y = rng.normal(size=(5, 1)), rng.normal(2.0, 1.0, size=(5, 1))
    ref = min(np.mean((X[:, 0] - Y[list(p), 0]) ** 2) for p in itertools.permutations(range(5)))
    for theta in (np.array([[1.0]]), np.array([[-1.0], [1.0]])):
        assert abs(sm.sliced_w2_squared(X, Y, theta) - ref) <= 1e-12
        assert abs(sm.sliced_w2_costs(X, Y, theta).sum() - ref) <= 1e-12


def test_eq1_eq5_long_trajectories_give_the_direction_mean_of_the_1d_costs():
    # 4000 agent states against a pool of 20000, K = 50: long enough that directions go in blocks
    rng = _rng(75)
    agent, expert, theta = rng.normal(size=(4000, 4)), rng.normal(0.5, 1.5, size=(20000, 4)), _theta(rng, 50, 4)
    per = np.array([sm.w2_1d_costs(agent @ t, expert @ t) for t in theta])  # (K, n), one direction at a time
    costs = sm.sliced_w2_costs(agent, expert, theta)
    assert np.max(np.abs(costs - per.mean(axis=0))) <= 1e-12 * np.max(per.mean(axis=0))
    assert abs(sm.sliced_w2_squared(agent, expert, theta) - per.sum(axis=1).mean()) <= 1e-12 * costs.sum()


# ---- Eq. (2): 1D W2² per atom -------------------------------------------------------------
@pytest.mark.parametrize("given", ["none", "both", "x_only", "y_only"])
def test_eq2_per_atom_costs_equal_rows_of_pot_monotone_plan(given):
    ot = _pot()
    rng = _rng(5)
    x, y = rng.normal(size=(3, 11)), rng.normal(size=(3, 7))  # 3 rows, each its own problem
    a = rng.dirichlet(np.ones(11)) if given in ("both", "x_only") else None
    b = rng.dirichlet(np.ones(7)) if given in ("both", "y_only") else None
    aa, bb = np.full(11, 1 / 11) if a is None else a, np.full(7, 1 / 7) if b is None else b
    ref = [(ot.emd_1d(x[k], y[k], aa, bb) * (x[k][:, None] - y[k]) ** 2).sum(axis=1) for k in range(3)]
    costs = sm.w2_1d_costs(x, y, a, b)  # the plan is unique: distinct atoms, strictly convex cost
    assert np.max(np.abs(costs - np.array(ref))) <= 1e-12
    assert np.max(np.abs(costs.sum(axis=1) - [ot.emd2_1d(x[k], y[k], aa, bb) for k in range(3)])) <= 1e-12
    assert np.array_equal(sm.w2_1d_costs(x[1], y[1], a, b), costs[1])  # a pair of (n,), (m,): one row, (n,)


def test_eq2_zero_weight_atoms_get_zero_cost():
    x, y = np.array([0.0, 1.0, 2.0, 5.0]), np.array([0.5, 1.5])
    c = sm.w2_1d_costs(x, y, np.array([0.5, 0.5, 0.0, 0.0]), np.array([0.5, 0.5]))
    assert c.shape == (4,) and np.array_equal(c[2:], [0.0, 0.0]) and c.sum() == pytest.approx(0.25, abs=1e-15)


def test_eq2_equal_size_1d_costs_sum_equals_bruteforce_over_permutations():
    x, y = _rng(7).normal(size=(2, 6))
    ref = min(np.mean((x - y[list(p)]) ** 2) for p in itertools.permutations(range(6)))
    assert abs(sm.w2_1d_costs(x, y).sum() - ref) <= 1e-12


def test_eq2_weighted_1d_costs_sum_equals_exact_lp():
    rng = _rng(6)
    x, y, a, b = rng.normal(size=4), rng.normal(size=3), rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(3))
    assert abs(sm.w2_1d_costs(x, y, a, b).sum() - _lp([x, y], [a, b], lambda t: (t[..., 0] - t[..., 1]) ** 2)) <= 1e-9


def test_eq2_unequal_size_1d_costs_equal_common_quantile_grid_oracle():
    rng = _rng(42)
    x, y = rng.normal(size=6), rng.normal(size=4)
    ref = _grid(x, [y], np.array([0.5, 0.5]), "tuple", 12) * 4  # ¼(x − y)² per tuple
    assert np.max(np.abs(sm.w2_1d_costs(x, y) - ref)) <= 1e-14


# ---- Eq. (5): the SCOTIL per-state cost ------------------------------------------------------
@pytest.mark.parametrize("m", [33, 47])
def test_eq5_sliced_w2_costs_equal_direction_mean_of_pot_plan_rows(m):
    ot = _pot()
    X, Y, theta = _problem(31, 33, m)
    u, v = theta @ X.T, theta @ Y.T
    ref = np.mean([(ot.emd_1d(u[k], v[k]) * (u[k][:, None] - v[k][None, :]) ** 2).sum(axis=1)
                   for k in range(len(theta))], axis=0)
    assert np.max(np.abs(sm.sliced_w2_costs(X, Y, theta) - ref)) <= 1e-12


def test_eq5_eq6_agent_equal_to_single_expert_gets_zero_cost():
    X, _, theta = _problem(9, 25, 25)
    assert np.max(sm.sliced_w2_costs(X, X, theta)) == 0.0
    assert max(np.max(sm.sliced_mw2_costs(X, [X], theta, part=p)) for p in ("tuple", "agent")) == 0.0
    # three copies: the barycenter (x + x + x) / 3 rounds, so zero up to float rounding squared
    assert np.max(sm.barycenter_w2_costs(X, [X, X, X], theta)) <= 1e-30


@pytest.mark.parametrize("m", [30, 45])
def test_eq5_eq6_costs_are_permutation_equivariant_in_agent_time_order(m):
    X, Y, theta = _problem(10, 30, m)
    experts = [Y, _rng(11).normal(size=(m, 3))]
    perm = _rng(12).permutation(30)
    for f in (lambda A: sm.sliced_w2_costs(A, Y, theta),
              lambda A: sm.sliced_mw2_costs(A, experts, theta, part="tuple"),
              lambda A: sm.sliced_mw2_costs(A, experts, theta, part="agent")):
        assert np.max(np.abs(f(X[perm]) - f(X)[perm])) <= 1e-15


def test_eq5_eq6_agent_factor_is_a_quarter_for_one_expert_and_5_36_for_five():
    agent, experts, theta = _smm_problem(28, (26,), 19)
    # two measures, λ = (1/2, 1/2): c = λ_0 λ_1 (u - x)², the same coupling as SW2
    C = sm.sliced_mw2_costs(agent, experts, theta)
    assert np.max(np.abs(C - 0.25 * sm.sliced_w2_costs(agent, experts[0], theta))) <= 1e-15
    agent, experts, theta = _smm_problem(29, (15,) * 5)  # κ = λ_a (1 − λ_a) = (1/6)(5/6)
    ratio = sm.sliced_mw2_costs(agent, experts, theta, part="agent") / sm.barycenter_w2_costs(agent, experts, theta)
    assert np.max(np.abs(ratio - 5 / 36)) <= 1e-12


# ---- Sec. 3.1: concatenate and subsample ----------------------------------------------------
def _chi2(draws, probabilities):
    """Pearson's χ² of the counts of ``draws`` (indices) against n·probabilities, and its degrees of freedom."""
    counts = np.bincount(draws, minlength=len(probabilities))
    expected = len(draws) * np.asarray(probabilities)
    return float(np.sum((counts - expected) ** 2 / expected)), len(probabilities) - 1


def _named_pool(lengths):
    """Demonstrations whose rows name themselves, (expert p, index), and their pool in concatenation order."""
    demos = [np.column_stack([np.full(T, p), np.arange(T)]).astype(float) for p, T in enumerate(lengths)]
    return demos, np.concatenate(demos)


def _pool_rows(states, pool):
    """The pool row of each drawn state (every drawn state must be a row of the pool)."""
    match = np.all(states[:, None, :] == pool[None], axis=2)  # (n, pool)
    assert match.any(axis=1).all(), "a drawn state is not a state of the demonstrations"
    return np.argmax(match, axis=1)


def test_sec3_1_a_subsample_of_the_whole_pool_without_replacement_holds_every_state_once():
    demos, pool = _named_pool((3, 5, 2))
    rows = _pool_rows(sm.concatenate_and_subsample(demos, 10, _rng(17)), pool)
    assert sorted(rows.tolist()) == list(range(10))


@pytest.mark.parametrize("replace", [False, True])
def test_sec3_1_every_pooled_state_is_equally_likely_so_expert_p_weighs_t_p_over_the_pool(replace):
    demos, pool = _named_pool((3, 5, 2))  # by length: expert p holds T_p of the 10 equally likely states
    if replace:
        rows = _pool_rows(sm.concatenate_and_subsample(demos, 40_000, _rng(18), replace=True), pool)
    else:  # 5 of 10 states per subsample, distinct, 1000 subsamples: each state in half of them
        subsamples = [_pool_rows(sm.concatenate_and_subsample(demos, 5, _rng(s)), pool) for s in range(1000)]
        assert all(len(set(r.tolist())) == 5 for r in subsamples)
        rows = np.concatenate(subsamples)
    chi2, dof = _chi2(rows, np.full(10, 0.1))
    assert chi2 < dof + 6 * np.sqrt(2 * dof)  # χ²_dof has mean dof, std √(2 dof): fails only for another law


@pytest.mark.parametrize("lengths", [(2, 30, 8), (1, 50), (6, 6, 6)])  # equal lengths: the concatenation's law
def test_sec3_1_equal_expert_weights_draw_a_state_of_expert_p_with_probability_one_over_p_t_p(lengths):
    demos, pool = _named_pool(lengths)  # row r of the pool is (expert, index): its draws name it
    s = sm.concatenate_and_subsample(demos, 60_000, _rng(70), replace=True, expert_weights="equal")
    draws = _pool_rows(s, pool)  # (n,) the pool row of each draw
    law = np.concatenate([np.full(T, 1 / (len(lengths) * T)) for T in lengths])  # 1/(P·T_p)
    chi2, dof = _chi2(draws, law)
    assert chi2 < dof + 6 * np.sqrt(2 * dof)  # χ²_dof has mean dof, std √(2 dof): fails only for another law
    by_length = _chi2(draws, np.full(len(pool), 1 / len(pool)))[0]
    assert (by_length < dof + 6 * np.sqrt(2 * dof)) == (len(set(lengths)) == 1)  # the two laws differ iff lengths do
    stats = pytest.importorskip("scipy.stats", reason="scipy.stats.chi2 gives the p-value of the χ² test")
    assert stats.chi2.sf(chi2, dof) > 1e-4




# ---- Eq. (3): one-dimensional multi-marginal W2 ---------------------------------------------
def test_eq3_barycentric_cost_is_half_weighted_pairwise_squares_and_agent_factor_term_plus_spread():
    rng = _rng(17)
    x, lam = rng.normal(size=(10, 4)), rng.dirichlet(np.ones(4))
    c, b = sm.barycentric_cost(x, lam), x[:, 1:] @ lam[1:] / (1 - lam[0])  # b: the experts' barycenter
    assert np.max(np.abs(c - 0.5 * np.einsum("i,j,nij->n", lam, lam, (x[:, :, None] - x[:, None, :]) ** 2))) <= 1e-14
    spread = ((x[:, 1:] - b[:, None]) ** 2) @ lam[1:]
    assert np.max(np.abs(c - lam[0] * (1 - lam[0]) * (x[:, 0] - b) ** 2 - spread)) <= 1e-14


@pytest.mark.parametrize("sizes", [(2, 2), (3, 2), (2, 3, 4), (4, 4, 4), (3, 4, 2)])
@pytest.mark.parametrize("uniform", [True, False])
def test_eq3_comonotone_multimarginal_cost_equals_exact_lp(sizes, uniform):
    rng = _rng(sum(sizes) + 10 * uniform)
    values = [rng.normal(size=n) for n in sizes]
    lam = np.full(len(sizes), 1 / len(sizes)) if uniform else rng.dirichlet(np.ones(len(sizes)))
    ref = _lp(values, [np.full(n, 1 / n) for n in sizes], lambda t: _bary(t, lam))
    result = sm.multimarginal_cost(values, lam)
    assert isinstance(result, float) and abs(result - ref) <= 1e-9


@pytest.mark.parametrize("sizes", [(9, 9, 9), (5, 8, 13, 3)])
def test_eq3_multimarginal_cost_equals_half_weighted_pairwise_pot_w2(sizes):
    ot = _pot()
    rng = _rng(18)
    values = [rng.normal(p, 1.0, size=n) for p, n in enumerate(sizes)]
    lam = rng.dirichlet(np.ones(len(sizes)))
    ref = 0.5 * sum(lam[i] * lam[j] * ot.emd2_1d(values[i], values[j])
                    for i in range(len(sizes)) for j in range(len(sizes)))
    assert abs(sm.multimarginal_cost(values, lam) - ref) <= 1e-10


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_eq3_mw2_1d_costs_equal_common_quantile_grid_oracle(part):
    rng = _rng(45)
    u, xs = rng.normal(size=6), [rng.normal(size=4), rng.normal(size=3)]
    lam = np.array([0.2, 0.5, 0.3])
    assert np.max(np.abs(sm.mw2_1d_costs([u, *xs], lam, part) - _grid(u, xs, lam, part, 12))) <= 1e-14


def test_eq3_rows_are_independent_problems_in_the_shape_of_measures_0_and_multimarginal_cost_sums_them():
    rng = _rng(46)
    V = [rng.normal(size=(3, n)) for n in (5, 4, 7)]
    rows = np.array([sm.mw2_1d_costs([v[k] for v in V]) for k in range(3)])
    assert rows.shape == (3, 5) and np.max(np.abs(sm.mw2_1d_costs(V) - rows)) <= 1e-15
    assert np.max(np.abs(sm.multimarginal_cost(V) - rows.sum(axis=1))) <= 1e-15  # shape (3,)


# ---- Eq. (4), (6): sliced multi-marginal SMW² and the SMMOTIL per-state cost -------------------
@pytest.mark.parametrize("lengths, n", [((30,) * 5, 30), ((30, 17, 44), 30), ((25,) * 4, 13), ((11, 31), 20)])
@pytest.mark.parametrize("uniform", [True, False])
def test_eq4_eq6_smw2_and_the_sum_of_tuple_costs_equal_half_weighted_pairwise_pot_sw2(lengths, n, uniform):
    ot = _pot()
    agent, experts, theta = _smm_problem(19, lengths, n)
    M = len(lengths) + 1
    lam = np.full(M, 1 / M) if uniform else _rng(20).dirichlet(np.ones(M))
    mus = [agent, *experts]  # ½ Σ_ij λ_i λ_j SW2²(μ_i, μ_j)
    ref = 0.5 * sum(lam[i] * lam[j] * ot.sliced_wasserstein_distance(mus[i], mus[j], projections=theta.T, p=2) ** 2
                    for i in range(M) for j in range(M))
    C = sm.sliced_mw2_costs(agent, experts, theta, None if uniform else lam, part="tuple")
    assert C.shape == (n,) and np.all(C >= 0) and abs(C.sum() - ref) <= 1e-12
    assert abs(sm.sliced_mw2_squared([agent, *experts], theta, None if uniform else lam) - ref) <= 1e-12


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_eq6_unequal_length_costs_equal_common_quantile_grid_oracle(part):
    # lengths 6 (agent), 4, 3: every quantile function is constant on the 12 cells of width 1/12
    agent, experts, theta = _smm_problem(32, (4, 3), 6)
    lam = np.array([0.2, 0.5, 0.3])
    ref = np.mean([_grid(t @ agent.T, [t @ e.T for e in experts], lam, part, 12) for t in theta], axis=0)
    assert np.max(np.abs(sm.sliced_mw2_costs(agent, experts, theta, lam, part) - ref)) <= 1e-14


def test_eq6_length_weights_are_mean_length_for_the_agent_then_each_length_over_the_sum_by_hand():
    demos = [np.zeros((T, 2)) for T in (2, 30, 16)]  # T̄ = 16: λ = (16, 2, 30, 16)/64
    assert np.allclose(sm.length_weights(demos), [0.25, 2 / 64, 30 / 64, 0.25], rtol=0, atol=1e-15)
    for P, T in [(5, 200), (3, 7), (1, 13), (7, 1)]:  # equal lengths: the equal weights, bit for bit
        assert np.array_equal(sm.length_weights([np.zeros((T, 1))] * P), np.full(P + 1, 1 / (P + 1)))


@pytest.mark.parametrize("lengths, n", [((2, 40, 25, 31), 30), ((30, 17, 44), 23)])
def test_eq4_eq6_length_weighted_smw2_and_tuple_costs_equal_half_lambda_weighted_pairwise_pot_sw2(lengths, n):
    ot = _pot()
    agent, experts, theta = _smm_problem(72, lengths, n)
    lam, mus = sm.length_weights(experts), [agent, *experts]
    ref = 0.5 * sum(lam[i] * lam[j] * ot.sliced_wasserstein_distance(mus[i], mus[j], projections=theta.T, p=2) ** 2
                    for i in range(len(mus)) for j in range(len(mus)))
    assert abs(sm.sliced_mw2_squared(mus, theta, lam) - ref) <= 1e-12
    assert abs(sm.sliced_mw2_costs(agent, experts, theta, lam, part="tuple").sum() - ref) <= 1e-12
    assert abs(lam[0] - 1 / (len(lengths) + 1)) <= 1e-15  # the agent keeps the paper's weight


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_eq4_eq6_long_trajectories_give_the_direction_mean_of_the_1d_costs(part):
    # the agent and 5 experts of 4000 states, K = 50: long enough that directions go in blocks
    rng = _rng(76)
    mus = [rng.normal(0.2 * p, 1.0 + 0.1 * p, size=(4000 - 7 * p, 4)) for p in range(6)]
    theta, lam = _theta(rng, 50, 4), rng.dirichlet(np.ones(6))
    per = np.array([sm.mw2_1d_costs([x @ t for x in mus], lam, part) for t in theta])  # (K, n)
    costs = sm.sliced_mw2_costs(mus[0], mus[1:], theta, lam, part)
    assert np.max(np.abs(costs - per.mean(axis=0))) <= 1e-12 * np.max(per.mean(axis=0))
    if part == "tuple":
        assert abs(sm.sliced_mw2_squared(mus, theta, lam) - per.sum(axis=1).mean()) <= 1e-12 * costs.sum()


# ---- Sec. 3.2: the barycenter identity and the agent-free term -------------------------------
@pytest.mark.parametrize("lengths, n", [((30, 30, 30, 30), 30), ((30, 17, 44), 23)])
def test_sec3_2_barycenter_costs_equal_pot_plan_to_quantile_averaged_barycenter(lengths, n):
    ot = _pot()
    agent, experts, theta = _smm_problem(26, lengths, n)
    lam = _rng(27).dirichlet(np.ones(len(lengths) + 1))
    omega = lam[1:] / (1 - lam[0])
    cums = [np.arange(1, T + 1) / T for T in lengths]
    q = np.unique(np.concatenate(cums))  # merged expert breakpoints
    w, ranks = np.diff(q, prepend=0.0), [np.searchsorted(c, q) for c in cums]
    b = sum(o * np.sort(theta @ e.T, axis=1)[:, r] for o, e, r in zip(omega, experts, ranks))  # (K, L)
    u = theta @ agent.T
    ref = np.mean([(ot.emd_1d(u[k], b[k], np.full(n, 1 / n), w) * (u[k][:, None] - b[k][None]) ** 2).sum(1)
                   for k in range(len(theta))], axis=0)
    assert np.max(np.abs(sm.barycenter_w2_costs(agent, experts, theta, lam) - ref)) <= 1e-12


@pytest.mark.parametrize("lengths, n", [((30, 30, 30), 30), ((30, 17, 44), 23)])
@pytest.mark.parametrize("uniform", [True, False])
def test_sec3_2_smw2_minus_agent_factor_times_sw2_to_barycenter_does_not_depend_on_agent(lengths, n, uniform):
    agent, experts, theta = _smm_problem(23, lengths, n)
    other = _rng(24).normal(2.0, 0.5, size=agent.shape)
    M = len(lengths) + 1
    lam = np.full(M, 1 / M) if uniform else _rng(25).dirichlet(np.ones(M))
    total = [sm.sliced_mw2_squared([a, *experts], theta, lam) for a in (agent, other)]
    rest = [t - lam[0] * (1 - lam[0]) * sm.barycenter_w2_costs(a, experts, theta, lam).sum()
            for t, a in zip(total, (agent, other))]
    assert abs(rest[0] - rest[1]) <= 1e-12
    assert abs(total[0] - total[1]) > 0.1  # the agent part genuinely changed


def test_sec3_2_agent_free_term_is_weighted_sw2_of_experts_to_barycenter():
    agent, experts, theta = _smm_problem(47, (20, 20, 20), 20)
    sorted_e = [np.sort(theta @ e.T, axis=1) for e in experts]  # (K, T) each, equal lengths
    bary = np.mean(sorted_e, axis=0)
    spread = sum(np.mean((s - bary) ** 2, axis=1) for s in sorted_e).mean() / 4  # Σ_p λ_p W2²(μ_p, ν̄)
    kappa_sw2 = 3 / 16 * sm.barycenter_w2_costs(agent, experts, theta).sum()  # κ = (1/4)(3/4)
    rest = sm.sliced_mw2_squared([agent, *experts], theta) - kappa_sw2
    assert abs(rest - spread) <= 1e-12


# ---- Sec. 3.3: costs to rewards, standardisation, the reward function -------------------------
@pytest.mark.parametrize("costs, n, kwargs, rewards", [
    ([0.0, 0.005, 0.05], 200, dict(alpha=2.0, beta=0.5), 2.0 * np.exp([0.0, -0.5, -5.0])),
    ([0.0, 0.01], 100, {}, None),  # the defaults: α = REWARD_ALPHA, β = REWARD_BETA
    ([0.0, 3.0], 10, dict(beta=0.0), [1.0, 1.0]),  # β = 0: the constant-reward control
    ([0.0, 0.005, 0.05], 200, dict(alpha=2.0, beta=0.5, transform="negative"), [0.0, -1.0, -10.0]),
    ([0.5], 1, dict(transform="negative"), [-0.5]),  # one atom
], ids=["exp", "exp-defaults", "exp-beta0", "negative", "negative-one-atom"])
def test_sec3_3_cost_to_reward_is_alpha_exp_minus_beta_n_cost_or_minus_n_cost_by_hand(costs, n, kwargs, rewards):
    if rewards is None:
        rewards = sm.REWARD_ALPHA * np.exp(-sm.REWARD_BETA * n * np.array(costs))
    assert np.max(np.abs(sm.cost_to_reward(np.array(costs), n, **kwargs) - rewards)) <= 1e-15


def test_sec3_3_standardizer_maps_s_to_s_minus_mean_over_std_fit_by_hand_on_the_pooled_experts():
    s = sm.Standardizer.fit([np.array([[0.0, 1.0], [4.0, 1.0]]), np.array([[2.0, 1.0]])])  # pool 0, 4, 2
    assert np.allclose(s.mean, [2.0, 1.0], rtol=0, atol=1e-15)
    assert np.allclose(s.std, [np.sqrt(8 / 3), sm.STD_FLOOR], rtol=1e-15, atol=0)  # σ² = (4 + 4 + 0) / 3
    assert np.allclose(s.transform([[6.0, 1.5]]), [[4 / np.sqrt(8 / 3), 0.5 / sm.STD_FLOOR]], rtol=1e-12)
    assert np.allclose(s.transform([6.0, 1.5]), [4 / np.sqrt(8 / 3), 0.5 / sm.STD_FLOOR], rtol=1e-12)  # one state
    given = sm.Standardizer(np.array([1.0, -1.0]), np.array([1.0, 2.0]))  # made from a mean and a std
    assert np.array_equal(given.transform([[1.0, 1.0], [3.0, 0.0]]), [[0.0, 1.0], [2.0, 0.5]])


@pytest.mark.parametrize("method, demos, kwargs", [
    ("scotil", [[[0.0], [4.0]], [[2.0]]], dict(scotil_exact_pool=True)),
    ("scotil", [[[0.0], [4.0]], [[2.0]]], dict(scotil_atoms=3)),  # the whole pool, drawn in some order
    ("smmotil", [[[0.0], [4.0], [2.0]]], dict(smmotil_part="agent")),  # one expert: its own barycenter
    ("smmotil", [[[0.0], [4.0], [2.0]]], dict(smmotil_part="tuple")),  # and no spread
], ids=["scotil-exact-pool", "scotil-subsample", "smmotil-agent", "smmotil-tuple"])
@pytest.mark.parametrize("transform", ["exp", "negative"])
def test_sec3_3_rewards_of_three_1d_states_are_the_formula_by_hand(method, demos, kwargs, transform):
    # Pooled experts 0, 4, 2: mean 2, std s = √(8/3) (σ² = 8/3). d = 1: every direction is ±1, which
    # flips both orders alike, so the agent's states 6, 1, 2 match the experts' by rank: 6 -> 4, 1 -> 0,
    # 2 -> 2, standardised gaps 2/s, 1/s, 0. c_t = gap² / n with n = 3, so n·c_t = 4·3/8, 3/8, 0.
    n_c = np.array([1.5, 0.375, 0.0])
    fn = sm.imitation_reward_fn(method, [np.array(d) for d in demos], 0, n_directions=3, alpha=2.0, beta=0.5,
                                transform=transform, **kwargs)
    expected = 2.0 * np.exp(-0.5 * n_c) if transform == "exp" else -n_c
    for seed in range(3):
        assert np.max(np.abs(fn(np.array([[6.0], [1.0], [2.0]]), seed) - expected)) <= 1e-12


@pytest.mark.parametrize("method, part, exact", [("scotil", "agent", False), ("scotil", "agent", True),
                                                 ("smmotil", "agent", False), ("smmotil", "tuple", False)])
def test_sec3_3_reward_fn_is_the_documented_composition(method, part, exact):
    demos, agent = _demos(), _rng(51).normal(3.0, 3.0, size=(25, 4))
    fn = sm.imitation_reward_fn(method, demos, _rng(52), n_directions=7, alpha=2.0, beta=0.5,
                                smmotil_part=part, scotil_atoms=60, scotil_exact_pool=exact)
    mean, std = np.concatenate(demos).mean(axis=0), np.concatenate(demos).std(axis=0)  # the experts' pooled
    experts = [(d - mean) / std for d in demos]  # statistics
    target = np.concatenate(experts)
    if method == "scotil" and not exact:  # the subsample comes from the builder's rng
        target = sm.concatenate_and_subsample(experts, 60, _rng(52))
    calls = _rng(53)
    for episode in range(2):
        x = (agent[episode:] - mean) / std
        theta = sm.sample_directions(7, 4, _rng(100 + episode))  # the directions come from the call's rng
        if method == "scotil":
            costs = sm.sliced_w2_costs(x, target, theta)
        elif part == "agent":
            costs = sm.barycenter_w2_costs(x, experts, theta)
        else:
            costs = sm.sliced_mw2_costs(x, experts, theta) * 16 / 3  # / κ, κ = (1/4)(3/4)
        ref = 2.0 * np.exp(-0.5 * len(x) * costs)
        assert np.max(np.abs(fn(agent[episode:], 100 + episode) - ref)) <= 1e-12
        assert np.max(np.abs(fn(agent[episode:], calls) - ref)) > 0  # another rng, other directions


@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_sec3_3_reward_fn_a_shifted_agent_earns_less_and_a_far_state_least_at_its_time(method):
    demos = _demos(lengths=(200, 200, 200))
    fn = sm.imitation_reward_fn(method, demos, _rng(54))
    assert fn(demos[0] + 5.0, 7).mean() < 0.5 * fn(demos[0], 7).mean()  # same directions
    agent = demos[1].copy()
    agent[17] += 40.0  # one state far from every expert
    r = fn(agent, _rng(55))
    assert r.shape == (200,) and int(np.argmin(r)) == 17 and r[17] < 0.5 * np.median(r)


@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_sec3_3_reward_fn_defaults_are_the_paper_values(method):
    demos, agent = _demos(lengths=(100, 100, 100)), _rng(57).normal(3.0, 2.0, size=(30, 4))
    ours = sm.imitation_reward_fn(method, demos, _rng(58))(agent, 1)
    paper = sm.imitation_reward_fn(method, demos, _rng(58), n_directions=50, scotil_atoms=200)(agent, 1)
    assert np.array_equal(ours, paper)
    assert not np.array_equal(ours, sm.imitation_reward_fn(method, demos, _rng(58), n_directions=49,
                                                           scotil_atoms=200)(agent, 1))
    smallest = sm.imitation_reward_fn(method, demos, 0, n_directions=1, scotil_atoms=1)(agent[:1], 1)
    assert smallest.shape == (1,) and 0 < smallest[0] <= 1


@pytest.mark.parametrize("method, paper, other", [("scotil", "length", "equal"), ("smmotil", "equal", "length")])
def test_sec3_3_reward_fn_default_expert_weights_are_the_papers_and_the_other_weighting_changes_the_rewards(
        method, paper, other):
    demos, agent = _demos(lengths=(100, 12, 60)), _rng(73).normal(3.0, 2.0, size=(30, 4))
    ours = sm.imitation_reward_fn(method, demos, _rng(74), scotil_atoms=80)(agent, 1)
    assert sm.PAPER_WEIGHTS[method] == paper
    assert np.array_equal(ours, sm.imitation_reward_fn(method, demos, _rng(74), scotil_atoms=80,
                                                       expert_weights=paper)(agent, 1))
    assert not np.allclose(ours, sm.imitation_reward_fn(method, demos, _rng(74), scotil_atoms=80,
                                                        expert_weights=other)(agent, 1))


@pytest.mark.parametrize("method, part", [("scotil", "agent"), ("smmotil", "agent"), ("smmotil", "tuple")])
def test_sec3_3_reward_fn_with_the_other_expert_weights_is_the_documented_composition(method, part):
    demos, agent = _demos(lengths=(40, 7, 25)), _rng(75).normal(3.0, 3.0, size=(25, 4))
    by = "equal" if method == "scotil" else "length"
    fn = sm.imitation_reward_fn(method, demos, _rng(76), n_directions=7, smmotil_part=part, scotil_atoms=90,
                                expert_weights=by)
    mean, std = np.concatenate(demos).mean(axis=0), np.concatenate(demos).std(axis=0)
    experts = [(d - mean) / std for d in demos]
    x, theta = (agent - mean) / std, sm.sample_directions(7, 4, _rng(77))
    if method == "scotil":  # 90 > 72 pooled states: the equal-weight subsample draws with replacement
        costs = sm.sliced_w2_costs(x, sm.concatenate_and_subsample(experts, 90, _rng(76), True, "equal"), theta)
    elif part == "agent":
        costs = sm.barycenter_w2_costs(x, experts, theta, sm.length_weights(experts))
    else:
        costs = sm.sliced_mw2_costs(x, experts, theta, sm.length_weights(experts)) * 16 / 3  # / κ, λ_a = 1/4
    assert np.max(np.abs(fn(agent, 77) - np.exp(-len(x) * costs))) <= 1e-12


@pytest.mark.parametrize("part", ["agent", "tuple"])
def test_sec3_3_eq6_with_equal_lengths_smmotil_by_length_is_the_equal_weighting_bit_for_bit(part):
    demos, agent = _demos(lengths=(50, 50, 50, 50)), _rng(78).normal(3.0, 2.0, size=(40, 4))
    equal = sm.imitation_reward_fn("smmotil", demos, 0, smmotil_part=part, expert_weights="equal")
    length = sm.imitation_reward_fn("smmotil", demos, 0, smmotil_part=part, expert_weights="length")
    for seed in range(3):
        assert np.array_equal(length(agent, seed), equal(agent, seed))


@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_sec3_3_reward_fn_rewards_depend_on_the_states_and_the_rng_of_the_call_only(method):
    demos, agent = _demos(), _rng(55).normal(3.0, 2.0, size=(30, 4))
    a = sm.imitation_reward_fn(method, demos, _rng(56), scotil_atoms=80)
    b = sm.imitation_reward_fn(method, demos, 56, scotil_atoms=80)  # the same subsample from a seed
    calls = _rng(3)
    first, again = a(agent, calls), a(agent, calls)
    assert not np.array_equal(first, again)  # a Generator advances: new directions each episode
    assert np.array_equal(first, b(agent, _rng(3)))
    assert np.array_equal(a(agent, 3), b(agent, np.random.SeedSequence(3)))  # a seed repeats its draws
    # no random state of its own: another caller's calls in between (an evaluation) change nothing
    alone = [a(agent, rng) for rng in np.random.SeedSequence(5).spawn(2)]
    for rng, ref in zip(np.random.SeedSequence(5).spawn(2), alone):
        a(agent[:10] + 1.0, _rng(64))
        assert np.array_equal(a(agent, rng), ref)


def _constant_coordinate_demos():
    demos = [np.column_stack([d, np.full(len(d), 0.5)]) for d in _demos()]  # coordinate 4 constant
    return demos, [d[:, :4] for d in demos]


@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_sec3_3_reward_fn_leaves_out_a_coordinate_constant_in_every_expert(method):
    demos, reduced_demos = _constant_coordinate_demos()
    agent = demos[0].copy()
    agent[:, 4] += 0.01
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the warning is a rule of this file (test_rule_...)
        fn = sm.imitation_reward_fn(method, demos, _rng(65), scotil_atoms=80)
    reduced = sm.imitation_reward_fn(method, reduced_demos, _rng(65), scotil_atoms=80)
    r = fn(agent, 6)
    assert np.array_equal(r, reduced(agent[:, :4], 6))  # the same rewards as without the coordinate
    assert np.array_equal(r, fn(demos[0], 6)) and r.min() > 0.0  # not a silent 0 for 0.01 off


# ---- This file's own input rules: its constants, bounds, tolerances, dtypes and messages -------
# Not graded (``python test_smmotil.py --rules`` adds them): a student's file may check its inputs its own way.
def test_rule_documented_constants_have_their_documented_values():
    assert sm.MAX_ABS == 1e150 and sm.STD_FLOOR == 1e-6 and sm.REWARD_ALPHA == sm.REWARD_BETA == 1.0


def test_rule_rng_takes_what_default_rng_takes_and_a_seed_gives_the_same_numbers():
    ref = sm.sample_directions(5, 4, np.random.default_rng(3))
    for rng in (3, np.int64(3), np.random.SeedSequence(3), np.random.PCG64(3), np.random.default_rng(3)):
        assert np.array_equal(sm.sample_directions(5, 4, rng), ref)
    assert sm.sample_directions(5, 4, None).shape == (5, 4)


@pytest.mark.parametrize("n_atoms, replace", [(5, False), (7, False), (50, True)])  # with replacement: any size
def test_rule_the_subsample_is_generator_choice_on_the_pool_and_a_seed_repeats_it(n_atoms, replace):
    demos = [np.arange(8.0).reshape(4, 2), 10 + np.arange(6.0).reshape(3, 2)]  # pool rows 0..6, in order
    s = sm.concatenate_and_subsample(demos, n_atoms, _rng(17), replace=replace)
    assert np.array_equal(s, np.concatenate(demos)[_rng(17).choice(7, size=n_atoms, replace=replace)])
    assert np.array_equal(sm.concatenate_and_subsample(demos, n_atoms, 17, replace=replace), s)


def test_rule_the_equal_weight_subsample_is_generator_choice_with_the_law_as_p():
    demos = [np.arange(4.0).reshape(2, 2), 10 + np.arange(8.0).reshape(4, 2)]
    s = sm.concatenate_and_subsample(demos, 9, _rng(71), replace=True, expert_weights="equal")
    p = [0.25, 0.25, 0.125, 0.125, 0.125, 0.125]
    assert np.array_equal(s, np.concatenate(demos)[_rng(71).choice(6, size=9, replace=True, p=p)])
    assert np.array_equal(sm.concatenate_and_subsample(demos, 9, 71, True, "equal"), s)


@pytest.mark.parametrize("name, call", [  # the functions that take states, and the argument they name
    ("agent", lambda s: sm.sliced_w2_squared(s, np.zeros((2, 4)), np.eye(4))),
    ("expert", lambda s: sm.sliced_w2_costs(np.zeros((2, 4)), s, np.eye(4))),
    ("experts[0]", lambda s: sm.barycenter_w2_costs(np.zeros((2, 4)), [s], np.eye(4))),
    ("measures[1]", lambda s: sm.sliced_mw2_squared([np.zeros((2, 4)), s], np.eye(4))),
    ("demonstrations[0]", lambda s: sm.Standardizer.fit([s]).std),
])
def test_rule_magnitude_bound_max_abs_is_inclusive_and_scaled_by_sqrt_d_for_states_only(name, call):
    states = np.zeros((2, 4))
    states[1, 2] = -0.5 * sm.MAX_ABS  # max |entry| · √4 = MAX_ABS: accepted, and the squares stay finite
    assert np.all(np.isfinite(call(states)))
    named = rf"(?<![\w\[]){re.escape(name)}(?![\w\]])"  # and the bound on max |entry| * sqrt(d), and the value
    with pytest.raises(ValueError, match=rf"^(?=.*{named})(?=.*sqrt\(d\)(?!\w))(?=.*1\.2e\+150)"):
        call(states * 1.2)  # 0.6 · MAX_ABS · √4 = 1.2e150 > MAX_ABS: refused
    assert sm.w2_1d_costs(np.full(4, -sm.MAX_ABS), np.zeros(4)).sum() == pytest.approx(sm.MAX_ABS ** 2)
    with pytest.raises(ValueError, match=r"^(?!.*sqrt)(?=.*\bx\b)(?=.*1\.2e\+150)"):  # not states: no √d
        sm.w2_1d_costs(np.full(4, -1.2 * sm.MAX_ABS), np.zeros(4))


def test_rule_unit_norm_and_simplex_tolerances_follow_the_input_dtype():
    off = _theta(_rng(0), 4, 3) * (1 + 1e-6)  # |norm - 1| = 1e-6: within float32 rounding, not float64
    for ok in (off.astype(np.float32), np.eye(3, dtype=int)):  # integers: exact
        assert sm.sliced_w2_squared(np.ones((5, 3)), np.zeros((4, 3)), ok) > 0
    for bad in (off, (off * (1 + 1e-3)).astype(np.float32)):  # float64 off by 1e-6, float32 off by 1e-3
        with pytest.raises(ValueError, match=r"\btheta\b"):
            sm.sliced_w2_squared(np.zeros((5, 3)), np.zeros((4, 3)), bad)
    points, thirds = [0.0, 1.0, 3.0], np.full(3, 1 / 3, dtype=np.float32)  # sum 1 + 3e-8: float32 rounding only
    assert sm.barycentric_cost(points, thirds) == pytest.approx(14 / 9, rel=1e-6)
    assert sm.barycentric_cost(points, [0, 1, 0]) == 0.0  # integers: exact
    for bad in (thirds.astype(np.float64), thirds * np.float32(1 + 1e-3)):
        with pytest.raises(ValueError, match=r"\bweights\b"):
            sm.barycentric_cost(points, bad)


def test_rule_a_stack_of_trajectories_is_accepted_as_their_list_everywhere():
    agent, experts, theta = _smm_problem(49, (12, 12, 12), 9)
    stack = np.stack(experts)  # (P, T, d)
    assert np.array_equal(sm.sliced_mw2_costs(agent, stack, theta), sm.sliced_mw2_costs(agent, experts, theta))
    assert np.array_equal(sm.barycenter_w2_costs(agent, stack, theta), sm.barycenter_w2_costs(agent, experts, theta))
    assert sm.sliced_mw2_squared(stack, theta) == sm.sliced_mw2_squared(experts, theta)
    assert np.array_equal(sm.concatenate_and_subsample(stack, 7, 1), sm.concatenate_and_subsample(experts, 7, 1))
    assert np.array_equal(sm.Standardizer.fit(stack).std, sm.Standardizer.fit(experts).std)
    assert np.array_equal(sm.imitation_reward_fn("scotil", stack, 2, scotil_atoms=20)(agent, 3),
                          sm.imitation_reward_fn("scotil", experts, 2, scotil_atoms=20)(agent, 3))


def test_rule_float32_inputs_give_the_float64_results_of_the_same_values():
    agent, experts, theta = _smm_problem(66, (20, 15), 12)
    a32, e32, t32 = agent.astype(np.float32), [e.astype(np.float32) for e in experts], theta.astype(np.float32)
    a64, e64 = a32.astype(np.float64), [e.astype(np.float64) for e in e32]
    assert np.array_equal(sm.sliced_w2_costs(a32, e32[0], theta), sm.sliced_w2_costs(a64, e64[0], theta))
    assert np.array_equal(sm.sliced_mw2_costs(a32, e32, theta), sm.sliced_mw2_costs(a64, e64, theta))
    assert sm.sliced_mw2_squared([a32, *e32], theta) == sm.sliced_mw2_squared([a64, *e64], theta)
    lam32 = np.array([0.2, 0.3, 0.5], dtype=np.float32)
    assert np.array_equal(sm.mw2_1d_costs([a32[:, 0], e32[0][:, 0], e32[1][:, 0]], lam32),
                          sm.mw2_1d_costs([a64[:, 0], e64[0][:, 0], e64[1][:, 0]], lam32.astype(np.float64)))
    # float32 directions: unit vectors to float32 precision only, accepted, float32-close results
    assert np.abs(np.linalg.norm(t32.astype(np.float64), axis=1) - 1).max() > 1e-9
    ref = sm.sliced_mw2_costs(a64, e64, theta)
    assert np.max(np.abs(sm.sliced_mw2_costs(a64, e64, t32) - ref)) <= 1e-5 * np.max(ref)
    fn, states = sm.imitation_reward_fn("smmotil", [e.astype(np.float32) for e in _demos()], 0), _demos()[0]
    assert np.array_equal(fn(states.astype(np.float32), 1), fn(states.astype(np.float32).astype(float), 1))


@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_rule_a_coordinate_left_out_is_named_in_a_warning_that_points_at_the_caller(method):
    demos, _ = _constant_coordinate_demos()
    with pytest.warns(UserWarning, match=r"\b4\b") as record:
        sm.imitation_reward_fn(method, demos, _rng(65), scotil_atoms=80)
    assert os.path.basename(record[0].filename) != os.path.basename(sm.__file__)  # points at the caller
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning when every coordinate varies
        sm.imitation_reward_fn(method, _demos(), 0, scotil_atoms=80)


# Bad input: the exception type, the argument named and the value given
_X, _TH, Z, V, T = np.zeros((4, 3)), np.eye(3), np.zeros, ValueError, TypeError


def _reward(method="smmotil", rng=0, demos=(np.ones((5, 3)), Z((4, 3))), **kwargs):
    return sm.imitation_reward_fn(method, demos, rng, **kwargs)


_BAD = [  # (equation-argument, call, exception, the argument named, tokens shown: the value given, the expected)
    ("eq1-K-float", lambda: sm.sample_directions(2.5, 3, 0), T, "K", "2.5"),
    ("eq1-K-bool", lambda: sm.sample_directions(True, 3, 0), T, "K", "True"),
    ("eq1-d-zero", lambda: sm.sample_directions(3, 0, 0), V, "d", "0"),
    ("eq1-K-beyond-memory", lambda: sm.sample_directions(10**12, 4, 0), MemoryError, "K", "1000000000000"),
    ("eq1-rng-bool", lambda: sm.sample_directions(3, 3, True), T, "rng", ("True", "Generator")),
    ("eq1-rng-negative", lambda: sm.sample_directions(3, 3, -1), V, "rng", ("-1", "Generator")),
    ("eq1-agent-ragged", lambda: sm.sliced_w2_squared([[0.0, 0.0], [1.0]], _X, _TH), V, "agent", None),
    ("eq2-x-3d", lambda: sm.w2_1d_costs(Z((2, 2, 2)), Z(2)), V, "x", ("(2, 2, 2)", "(K, n)")),
    ("eq2-y-1d-for-rows", lambda: sm.w2_1d_costs(Z((2, 3)), Z(3)), V, "y", ("(3,)", "(2, m)")),
    ("eq2-y-rows-for-1d", lambda: sm.w2_1d_costs(Z(3), Z((2, 3))), V, "y", ("(2, 3)", "(m,)")),
    ("eq2-y-rows", lambda: sm.w2_1d_costs(Z((2, 3)), Z((3, 3))), V, "y", ("(3, 3)", "(2, m)")),
    ("eq2-x_weights-size", lambda: sm.w2_1d_costs(Z(3), Z(2), [0.5, 0.5]), V, "x_weights", ("(2,)", "(3,)")),
    ("eq2-y_weights-sum", lambda: sm.w2_1d_costs(Z(3), Z(2), None, [0.5, 0.6]), V, "y_weights", "1.1"),
    ("eq2-y_weights-negative", lambda: sm.w2_1d_costs(Z(3), Z(2), None, [1.5, -0.5]), V, "y_weights", "-0.5"),
    ("eq5-agent-1d", lambda: sm.sliced_w2_costs(Z(3), _X, _TH), V, "agent", ("(3,)", "(n, d)")),
    ("eq5-agent-nan", lambda: sm.sliced_w2_costs(np.diag([np.nan, np.inf, 0.0]), _X, _TH), V, "agent", "2"),
    ("eq5-agent-complex", lambda: sm.sliced_w2_costs(_X.astype(complex), _X, _TH), T, "agent", "complex128"),
    ("eq5-expert-d", lambda: sm.sliced_w2_costs(_X, Z((4, 2)), _TH), V, "expert", ("(4, 2)", "(m, 3)")),
    ("eq5-theta-1d", lambda: sm.sliced_w2_costs(_X, _X, Z(3)), V, "theta", ("(3,)", "(K, 3)")),
    ("eq5-theta-not-unit", lambda: sm.sliced_w2_costs(_X, _X, np.diag([1.0, 2.0, 1.0])), V, "theta", "2.0"),
    ("eq5-theta-short-row", lambda: sm.sliced_w2_costs(_X, _X, np.diag([1.0, 0.5, 1.2])), V, "theta", "0.5"),  # worst
    ("sec3_1-demonstrations-empty", lambda: sm.concatenate_and_subsample([], 3, 0), V, "demonstrations", "[]"),
    ("sec3_1-demonstrations-2d", lambda: sm.concatenate_and_subsample(_X, 3, 0), V, "demonstrations", "(4, 3)"),
    ("sec3_1-demonstrations[1]-d", lambda: sm.concatenate_and_subsample([_X, Z((2, 2))], 3, 0), V, "demonstrations[1]",
     ("(2, 2)", "(T_p, 3)")),
    ("sec3_1-n_atoms-zero", lambda: sm.concatenate_and_subsample([_X], 0, 0), V, "n_atoms", "0"),
    ("sec3_1-n_atoms-over-pool", lambda: sm.concatenate_and_subsample([_X], 5, 0), V, "n_atoms", "5"),
    ("sec3_1-replace-int", lambda: sm.concatenate_and_subsample([_X], 2, 0, replace=1), T, "replace", "1"),
    ("eq3-points-empty", lambda: sm.barycentric_cost(Z((0, 3)), [0.5, 0.5]), V, "points", ("(0, 3)", "(..., M)")),
    ("eq3-points-scalar", lambda: sm.barycentric_cost(1.0, [1.0]), V, "points", "()"),
    ("eq3-weights-size", lambda: sm.barycentric_cost(Z(3), [0.5, 0.5]), V, "weights", "(2,)"),
    ("eq3-measures-one", lambda: sm.multimarginal_cost((Z((2, 2)),)), V, "measures", "tuple"),
    ("eq3-measures[1]-3d", lambda: sm.mw2_1d_costs([Z(3), Z((1, 1, 1))]), V, "measures[1]", ("(1, 1, 1)", "(K, n_p)")),
    ("eq3-measures[1]-rows", lambda: sm.mw2_1d_costs([Z((2, 3)), Z((3, 3))]), V, "measures[1]", ("(3, 3)", "(2,)")),
    ("eq3-measures[1]-rows-for-1d", lambda: sm.mw2_1d_costs([Z(3), Z((2, 3))]), V, "measures[1]", ("(2, 3)", "()")),
    ("eq3-part", lambda: sm.mw2_1d_costs([Z(3), Z(3)], part="all"), V, "part", "'all'"),
    ("eq3-weights-sum", lambda: sm.mw2_1d_costs([Z(3), Z(3)], [0.3, 0.3]), V, "weights", "0.6"),
    ("eq3-weights[0]-agent", lambda: sm.mw2_1d_costs([Z(3), Z(3)], [1.0, 0.0], part="agent"), V, "weights[0]", "1.0"),
    ("eq4-measures-one", lambda: sm.sliced_mw2_squared([[[1.0, 2.0]]], [[1.0, 0.0]]), V, "measures", "[[[1.0, 2.0]]]"),
    ("eq4-theta-d", lambda: sm.sliced_mw2_squared([Z((4, 2))] * 2, _TH), V, "theta", ("(3, 3)", "(K, 2)")),
    ("eq4-weights-sum", lambda: sm.sliced_mw2_squared([_X, _X], _TH, [0.3, 0.3]), V, "weights", "0.6"),
    ("eq6-experts-empty", lambda: sm.sliced_mw2_costs(_X, [], _TH), V, "experts", "[]"),
    ("eq6-experts[0]-d", lambda: sm.sliced_mw2_costs(_X, [Z((4, 2))], _TH), V, "experts[0]", ("(4, 2)", "(T_p, 3)")),
    ("eq6-part", lambda: sm.sliced_mw2_costs(_X, [_X], _TH, part="expert"), V, "part", "'expert'"),
    ("sec3_2-weights[0]", lambda: sm.barycenter_w2_costs(_X, [_X], _TH, [1.0, 0.0]), V, "weights[0]", "1.0"),
    ("sec3_3-costs-2d", lambda: sm.cost_to_reward(Z((2, 2)), 4), V, "costs", ("(2, 2)", "(n_states,)")),
    ("sec3_3-costs-negative", lambda: sm.cost_to_reward([-1e-3], 10), V, "costs", "-0.001"),
    ("sec3_3-n-zero", lambda: sm.cost_to_reward([0.1], 0), V, "n", "0"),
    ("sec3_3-alpha-zero", lambda: sm.cost_to_reward([0.1], 10, alpha=0.0), V, "alpha", ("0.0", "> 0")),
    ("sec3_3-alpha-bool", lambda: sm.cost_to_reward([0.1], 10, alpha=True), T, "alpha", "True"),
    ("sec3_3-beta-inf", lambda: sm.cost_to_reward([0.1], 10, beta=np.inf), V, "beta", ("inf", ">= 0")),
    ("sec3_3-transform", lambda: sm.cost_to_reward([0.1], 10, transform="linear"), V, "transform", "'linear'"),
    ("sec3_3-mean-2d", lambda: sm.Standardizer(Z((2, 2)), np.ones(2)), V, "mean", ("(2, 2)", "(d,)")),
    ("sec3_3-std-zero", lambda: sm.Standardizer(Z(2), np.array([1.0, 0.0])), V, "std", "0.0"),
    ("sec3_3-std-length", lambda: sm.Standardizer(Z(2), np.ones(3)), V, "std", ("(3,)", "(2,)")),
    ("sec3_3-demonstrations[0]-0d", lambda: sm.Standardizer.fit([0.0]), V, "demonstrations[0]", ("()", "(T_p, d)")),
    ("sec3_3-states-d", lambda: sm.Standardizer.fit([_X]).transform(Z((2, 2))), V, "states", ("(2, 2)", "(n, 3)")),
    ("sec3_3-method", lambda: _reward("pwil"), V, "method", "'pwil'"),
    ("sec3_3-demonstrations-int", lambda: _reward(demos=5), V, "demonstrations", "int 5"),
    ("sec3_3-rng-bool", lambda: _reward(rng=True), T, "rng", "True"),
    ("sec3_3-n_directions", lambda: _reward(n_directions=0), V, "n_directions", "0"),
    ("sec3_3-alpha-negative", lambda: _reward(alpha=-1.0), V, "alpha", "-1.0"),
    ("sec3_3-smmotil_part", lambda: _reward(smmotil_part="all"), V, "smmotil_part", "'all'"),
    ("sec3_3-scotil_atoms-float", lambda: _reward(scotil_atoms=2.0), T, "scotil_atoms", "2.0"),
    ("sec3_3-scotil_atoms-over-pool", lambda: _reward("scotil", scotil_atoms=10), V, "scotil_atoms", "10"),
    ("sec3_3-scotil_exact_pool-str", lambda: _reward(scotil_exact_pool="no"), T, "scotil_exact_pool", "'no'"),
    ("sec3_3-expert_weights", lambda: _reward(expert_weights="paper"), V, "expert_weights", "'paper'"),
    ("sec3_3-scotil_exact_pool-equal", lambda: _reward("scotil", scotil_exact_pool=True, expert_weights="equal"), V,
     "scotil_exact_pool", "True"),
    ("sec3_1-expert_weights", lambda: sm.concatenate_and_subsample([_X], 2, 0, expert_weights=1), V, "expert_weights",
     "int 1"),
    ("sec3_1-equal-without-replace", lambda: sm.concatenate_and_subsample([_X], 2, 0, expert_weights="equal"), V,
     "replace", "False"),
    ("eq6-length_weights-demonstrations", lambda: sm.length_weights([]), V, "demonstrations", "[]"),
    ("sec3_3-demonstrations-1d", lambda: _reward(demos=Z(5)), V, "demonstrations", ("(5,)", "(T_p, 1)")),
    ("sec3_3-demonstrations-constant", lambda: _reward(demos=[Z((5, 3))]), V, "demonstrations", None),
    ("sec3_3-next_observations-d", lambda: _reward()(Z((3, 2)), 0), V, "next_observations", ("(3, 2)", "(n, 3)")),
    ("sec3_3-rng-of-the-call", lambda: _reward()(_X, "x"), T, "rng", ("str 'x'", "Generator")),
]


@pytest.mark.parametrize("call, exc, name, shown", [row[1:] for row in _BAD], ids=[row[0] for row in _BAD])
def test_rule_bad_input_raises_an_error_naming_the_argument_the_value_given_and_the_expected(call, exc, name, shown):
    with pytest.raises(exc, match=rf"(?<![\w\[]){re.escape(name)}(?![\w\]])") as info:
        call()
    message = str(info.value)
    assert "\n" not in message  # one line: no array repr, no numpy message left unexplained
    assert "inhomogeneous" not in message
    for token in [shown] if isinstance(shown, str) else shown or []:
        assert re.search(rf"(?<![\w.]){re.escape(token)}(?![\w.])", message), (token, message)


@pytest.mark.parametrize("shape, hint", [((3, 50), True), ((5, 2), False)])  # d = 3 rows: K and d swapped?
def test_rule_a_wrong_theta_shape_gets_the_hint_k_and_d_swapped_only_when_theta_has_d_rows(shape, hint):
    with pytest.raises(ValueError, match=rf"\btheta\b.*\(K, 3\).*{re.escape(str(shape))}(?![\w.])") as info:
        sm.sliced_w2_costs(_X, _X, np.full(shape, shape[1] ** -0.5))
    assert ("swapped" in str(info.value)) == hint


# ---- The grading command: python test_smmotil.py [--rules] [--timeout S] student_smmotil.py -------
# Run as a script, this file starts pytest on itself with the plugin below (hooks live in plugins, not
# in test modules); pytest imports it anew as a test module, on the file that SMMOTIL_UNDER_TEST names.
def _equations(name):
    """The rows a test counts in, from its name: test_eq1_eq5_x -> [(0, 1), "Eq. (1)"], [(0, 5), "Eq. (5)"]."""
    rows, rest = [], name[len("test_"):]
    while match := re.match(r"(?:eq(\d+)|sec(\d+)_(\d+)|(rule))_", rest):
        eq, sec, sub, rule = match.groups()
        rows.append(((0, int(eq)), f"Eq. ({eq})") if eq else ((1, int(sec), int(sub)), f"Sec. {sec}.{sub}")
                    if sec else ((2,), "Rules"))
        rest = rest[match.end():]
    return rows or [((3,), "Other")]


def _running(frame, path):
    """The innermost public function of the file ``path`` on the stack from ``frame``, or None."""
    while frame is not None:
        code = frame.f_code
        if os.path.abspath(code.co_filename) == path and not code.co_name.startswith(("_", "<")):
            return f"{code.co_name} (line {frame.f_lineno})"
        frame = frame.f_back
    return None


class Grading:
    """pytest plugin of the grading command: leaves out the rules, bounds each test, prints the table."""

    def __init__(self, path, rules, timeout):
        self.path, self.rules, self.timeout = path, rules, timeout
        self.rows = {}  # nodeid -> the rows it counts in, from its name
        self.outcomes = {}  # nodeid -> ("passed" | "failed" | "skipped", the first line of the reason)
        self.load_error = None

    def pytest_collection_modifyitems(self, config, items):
        name = {item: getattr(item, "originalname", item.name) for item in items}  # without parameters
        rules = [item for item in items if name[item].startswith("test_rule_")]
        if not self.rules:
            items[:] = [item for item in items if item not in rules]
            config.hook.pytest_deselected(items=rules)
        self.rows = {item.nodeid: _equations(name[item]) for item in items}
        modules = [item.module for item in items if getattr(item, "module", None)]
        self.load_error = getattr(modules[0], "LOAD_ERROR", None) if modules else None
        for oracle in ("ot", "scipy.optimize"):  # the test-only oracles load now, outside each test's bound
            try:
                importlib.import_module(oracle)
            except ImportError:
                pass  # their tests skip, with the reason

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_call(self, item):
        if not hasattr(signal, "setitimer"):  # Windows has no SIGALRM: no bound
            yield
            return

        def stop(signum, frame):  # the test's own code, or the student's, stops here with an error
            running = _running(frame, self.path)
            raise TimeoutError(f"{running} did not return within {self.timeout:g} s" if running
                               else f"the test did not end within {self.timeout:g} s")

        previous = signal.signal(signal.SIGALRM, stop)
        signal.setitimer(signal.ITIMER_REAL, self.timeout, self.timeout)  # and again, if it is caught
        try:
            yield
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)

    def pytest_runtest_logreport(self, report):
        crash = getattr(report.longrepr, "reprcrash", None)
        reason = crash.message if crash else report.longrepr[2] if isinstance(report.longrepr, tuple) else ""
        reason = " ".join(str(reason).removeprefix("Skipped: ").split())  # one line
        reason = reason if len(reason) <= 160 else reason[:159] + "…"
        if report.failed:  # in any phase
            self.outcomes[report.nodeid] = ("failed", reason)
        elif report.skipped:
            self.outcomes.setdefault(report.nodeid, ("skipped", reason))
        elif report.when == "call":
            self.outcomes.setdefault(report.nodeid, ("passed", ""))

    def pytest_terminal_summary(self, terminalreporter):
        write = terminalreporter.write_line
        terminalreporter.write_sep("-", "by equation: passed/run (a test named for two counts in both)")
        if self.load_error:  # said once; each test failed with it
            write(f"{self.load_error} (the file does not import: every test fails)")
        table = {}
        for nodeid, (outcome, reason) in self.outcomes.items():
            for key, label in self.rows.get(nodeid, _equations(nodeid.split("::")[-1])):
                table.setdefault((key, label), []).append((nodeid.split("::")[-1], outcome, reason))
        for (_, label), tests in sorted(table.items()):
            passed = sum(outcome == "passed" for _, outcome, _ in tests)
            skipped = [reason for _, outcome, reason in tests if outcome == "skipped"]
            note = f"   {len(skipped)} skipped: " + "; ".join(dict.fromkeys(skipped)) if skipped else ""
            write(f"{label:<10}{passed:>4}/{len(tests) - len(skipped)}{note}")
            for name, outcome, reason in tests:
                if outcome == "failed" and not self.load_error:
                    write(f"    {name}: {reason}")


def main(argv=None):
    """The grading command; returns pytest's exit code."""
    parser = argparse.ArgumentParser(prog="python test_smmotil.py", description=(
        "Grade a copy of smmotil.py: the tests named for an equation or section, a table by equation, "
        "then pytest's tally. Options after the file go to pytest (e.g. -k eq2, --tb=short)."))
    parser.add_argument("path", help="the student's smmotil.py (any file name)")
    parser.add_argument("--rules", action="store_true", help="also run this file's input rules (test_rule_...)")
    parser.add_argument("--timeout", type=float, default=10.0, metavar="S",
                        help="seconds each test may take before it fails (default 10; POSIX only)")
    args, pytest_args = parser.parse_known_args(argv)
    if not os.path.isfile(args.path):
        parser.error(f"{args.path} is not a file")
    if not args.timeout > 0:
        parser.error(f"--timeout must be > 0 seconds, got {args.timeout:g}")
    path = os.path.abspath(args.path)
    os.environ["SMMOTIL_UNDER_TEST"] = path
    for backend in ("PYTORCH", "JAX", "TENSORFLOW", "CUPY"):  # POT's oracles need its numpy backend only
        os.environ.setdefault(f"POT_BACKEND_DISABLE_{backend}", "1")
    return pytest.main([os.path.abspath(__file__), "-q", "--tb=no", "-rN", "-p", "no:cacheprovider", *pytest_args],
                       plugins=[Grading(path, args.rules, args.timeout)])


if __name__ == "__main__":
    sys.exit(main())
