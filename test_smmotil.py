"""Tests of smmotil.py: every identity the paper claims, checked by a number."""

import itertools

import numpy as np
import pytest

import smmotil
from smmotil import (
    Standardizer,
    barycenter_w2_costs,
    barycentric_cost,
    concatenate_and_subsample,
    cost_to_reward,
    imitation_reward_fn,
    multimarginal_cost,
    mw2_1d_costs,
    sample_directions,
    sliced_mw2_costs,
    sliced_mw2_squared,
    sliced_w2_costs,
    sliced_w2_squared,
    w2_1d_costs,
)

# =========================================================================================
# 1. smmotil.py, the optimal-transport rewards (in the paper's order)
# =========================================================================================
_OT_POT_REASON = "POT (import ot) is the test-only oracle for sliced and 1D OT"
_OT_SCIPY_REASON = "scipy.optimize.linprog is the test-only exact-LP oracle"


def _ot_rng(seed):
    return np.random.default_rng(seed)


def _ot_pot():
    return pytest.importorskip("ot", reason=_OT_POT_REASON)


def _ot_lp(values, atom_weights, cost):
    """Exact min over the full coupling polytope of sum pi * cost(tuple); values: 1D arrays."""
    linprog = pytest.importorskip("scipy.optimize", reason=_OT_SCIPY_REASON).linprog
    shape = tuple(len(v) for v in values)
    c = cost(np.stack(np.meshgrid(*values, indexing="ij"), axis=-1)).ravel()
    rows, rhs = [], []
    for p, w in enumerate(atom_weights):
        for i in range(shape[p]):
            mask = np.zeros(shape)
            mask[(slice(None),) * p + (i,)] = 1.0
            rows.append(mask.ravel())
            rhs.append(w[i])
    res = linprog(c, A_eq=np.array(rows), b_eq=np.array(rhs), bounds=(0, None), method="highs")
    assert res.status == 0
    return res.fun


def _ot_grid_oracle(u, xs, lam, part, cells):
    """Per-atom costs of u on a common quantile grid of ``cells`` cells (each F^-1 constant on a cell)."""
    ref = np.zeros(len(u))
    for cell in range(cells):
        q = (cell + 0.5) / cells
        t = np.argsort(u, kind="stable")[int(q * len(u))]
        tup = np.array([u[t]] + [np.sort(x)[int(q * len(x))] for x in xs])
        if part == "tuple":
            c = barycentric_cost(tup, lam)
        else:
            c = lam[0] * (1 - lam[0]) * (tup[0] - lam[1:] @ tup[1:] / (1 - lam[0])) ** 2
        ref[t] += c / cells
    return ref


def _ot_problem(seed, n=40, m=40, d=3, K=25):
    rng = _ot_rng(seed)
    return rng.normal(size=(n, d)), rng.normal(0.5, 1.5, size=(m, d)), sample_directions(K, d, rng)


def _ot_smmotil_problem(seed, lengths, n=None, d=3, K=20):
    rng = _ot_rng(seed)
    n = lengths[0] if n is None else n
    experts = [rng.normal(0.3 * p, 1.0 + 0.1 * p, size=(T, d)) for p, T in enumerate(lengths)]
    return rng.normal(size=(n, d)), experts, sample_directions(K, d, rng)


# ---- Eq. (1): directions uniform on the sphere ------------------------------------------
def test_sample_directions_are_unit_and_isotropic():
    theta = sample_directions(20000, 3, _ot_rng(13))
    assert np.max(np.abs(np.linalg.norm(theta, axis=1) - 1.0)) <= 1e-15
    # E[theta theta^T] = I / d for the uniform law on the sphere; 20000 draws: sd ~ 0.002
    assert np.max(np.abs(theta.T @ theta / 20000 - np.eye(3) / 3)) <= 0.01


def test_magnitude_bound_is_inclusive_and_scaled_by_sqrt_d_for_states_only():
    theta = np.eye(4)
    assert sliced_w2_squared(np.full((2, 4), 5e149), np.zeros((2, 4)), theta) == pytest.approx(2.5e299, rel=1e-12)
    with pytest.raises(ValueError, match=r"agent must have max \|entry\| \* sqrt\(d\) <= 1e\+150.*got 1\.02e\+150"):
        sliced_w2_squared(np.full((2, 4), 5.1e149), np.zeros((2, 4)), theta)
    assert w2_1d_costs(np.full(4, 1e150), np.zeros(4)).sum() == pytest.approx(1e300, rel=1e-12)


def test_experts_may_be_one_three_dimensional_array():
    agent, experts, theta = _ot_smmotil_problem(49, (12, 12, 12), 9)
    assert np.array_equal(sliced_mw2_costs(agent, np.stack(experts), theta), sliced_mw2_costs(agent, experts, theta))


def test_sample_directions_are_reproducible_from_a_seed():
    a = sample_directions(5, 4, np.random.default_rng(np.random.SeedSequence(3)))
    b = sample_directions(5, 4, np.random.default_rng(np.random.SeedSequence(3)))
    assert np.array_equal(a, b)


# ---- Eq. (2): 1D W2² per atom ------------------------------------------------------------
def test_1d_costs_sum_equals_pot_emd2_1d_per_direction():
    ot = _ot_pot()
    X, Y, theta = _ot_problem(3, 33, 47)
    u, v = theta @ X.T, theta @ Y.T  # (K, n), (K, m)
    ref = np.array([ot.emd2_1d(u[k], v[k]) for k in range(theta.shape[0])])
    assert np.max(np.abs(w2_1d_costs(u, v).sum(axis=1) - ref)) <= 1e-10


def test_weighted_1d_costs_sum_equals_pot_emd2_1d():
    ot = _ot_pot()
    rng = _ot_rng(4)
    x, y = rng.normal(size=(6, 9)), rng.normal(size=(6, 5))
    a, b = rng.dirichlet(np.ones(9)), rng.dirichlet(np.ones(5))
    ref = np.array([ot.emd2_1d(x[k], y[k], a, b) for k in range(6)])
    assert np.max(np.abs(w2_1d_costs(x, y, a, b).sum(axis=1) - ref)) <= 1e-10


@pytest.mark.parametrize("weighted", [False, True])
def test_1d_per_atom_costs_equal_rows_of_pot_monotone_plan(weighted):
    ot = _ot_pot()
    rng = _ot_rng(5)
    x, y = rng.normal(size=11), rng.normal(size=7)
    a = rng.dirichlet(np.ones(11)) if weighted else np.full(11, 1 / 11)
    b = rng.dirichlet(np.ones(7)) if weighted else np.full(7, 1 / 7)
    G = ot.emd_1d(x, y, a, b)  # (n, m) unique optimal plan (distinct atoms, strictly convex cost)
    ours = w2_1d_costs(x, y, a, b) if weighted else w2_1d_costs(x, y)
    assert np.max(np.abs(ours - (G * (x[:, None] - y[None, :]) ** 2).sum(axis=1))) <= 1e-12


def test_1d_costs_with_one_weight_vector_take_the_other_uniform():
    ot = _ot_pot()
    rng = _ot_rng(41)
    x, y, b = rng.normal(size=(3, 8)), rng.normal(size=(3, 5)), rng.dirichlet(np.ones(5))
    ref = [(ot.emd_1d(x[k], y[k], np.full(8, 1 / 8), b) * (x[k][:, None] - y[k]) ** 2).sum(1) for k in range(3)]
    assert np.max(np.abs(w2_1d_costs(x, y, None, b) - np.array(ref))) <= 1e-12


def test_1d_costs_keep_the_shape_of_x():
    assert w2_1d_costs(np.arange(5.0), np.zeros(3)).shape == (5,)
    assert mw2_1d_costs([np.arange(5.0), np.zeros(3)]).shape == (5,)
    assert isinstance(multimarginal_cost([np.arange(5.0), np.zeros(3)]), float)
    assert multimarginal_cost([np.zeros((2, 5)), np.ones((2, 3))]).shape == (2,)


def test_1d_costs_with_only_x_weights_take_y_uniform():
    ot = _ot_pot()
    rng = _ot_rng(48)
    x, y, a = rng.normal(size=6), rng.normal(size=4), rng.dirichlet(np.ones(6))
    ref = (ot.emd_1d(x, y, a, np.full(4, 0.25)) * (x[:, None] - y) ** 2).sum(1)
    assert np.max(np.abs(w2_1d_costs(x, y, a) - ref)) <= 1e-12


def test_zero_weight_atoms_get_zero_cost():
    x, y = np.array([0.0, 1.0, 2.0, 5.0]), np.array([0.5, 1.5])
    c = w2_1d_costs(x, y, np.array([0.5, 0.5, 0.0, 0.0]), np.array([0.5, 0.5]))
    assert c.shape == (4,) and np.array_equal(c[2:], [0.0, 0.0]) and c.sum() == pytest.approx(0.25, abs=1e-15)


def test_weighted_1d_costs_sum_equals_exact_lp():
    rng = _ot_rng(6)
    x, y = rng.normal(size=4), rng.normal(size=3)
    a, b = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(3))
    ref = _ot_lp([x, y], [a, b], lambda t: (t[..., 0] - t[..., 1]) ** 2)
    assert abs(w2_1d_costs(x, y, a, b).sum() - ref) <= 1e-9


def test_equal_size_1d_costs_sum_equals_bruteforce_over_permutations():
    rng = _ot_rng(7)
    x, y = rng.normal(size=6), rng.normal(size=6)
    ref = min(np.mean((x - y[list(p)]) ** 2) for p in itertools.permutations(range(6)))
    assert abs(w2_1d_costs(x, y).sum() - ref) <= 1e-12


def test_unequal_size_1d_costs_equal_common_quantile_grid_oracle():
    rng = _ot_rng(42)
    x, y = rng.normal(size=6), rng.normal(size=4)
    ref = _ot_grid_oracle(x, [y], np.array([0.5, 0.5]), "tuple", 12) * 4  # ¼(x − y)² per tuple
    assert np.max(np.abs(w2_1d_costs(x, y) - ref)) <= 1e-14


# ---- Eq. (1) Monte Carlo, Eq. (5): sliced W2² and the SCOTIL per-state cost --------------
@pytest.mark.parametrize("n, m", [(40, 40), (37, 61), (200, 1000)])
def test_sliced_w2_squared_equals_pot_sliced_distance_squared(n, m):
    ot = _ot_pot()
    X, Y, theta = _ot_problem(1, n, m)
    ref = ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2) ** 2
    assert abs(sliced_w2_squared(X, Y, theta) - ref) <= 1e-10


@pytest.mark.parametrize("n, m", [(30, 30), (23, 50)])
def test_sum_of_sliced_w2_costs_equals_pot_sw2_squared(n, m):
    ot = _ot_pot()
    X, Y, theta = _ot_problem(2, n, m)
    c = sliced_w2_costs(X, Y, theta)
    assert c.shape == (n,) and np.all(c >= 0)
    assert abs(c.sum() - ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2) ** 2) <= 1e-12


@pytest.mark.parametrize("m", [33, 47])
def test_sliced_w2_costs_equal_direction_mean_of_pot_plan_rows(m):
    ot = _ot_pot()
    X, Y, theta = _ot_problem(31, 33, m)
    u, v = theta @ X.T, theta @ Y.T
    ref = np.mean([(ot.emd_1d(u[k], v[k]) * (u[k][:, None] - v[k][None, :]) ** 2).sum(axis=1)
                   for k in range(theta.shape[0])], axis=0)
    assert np.max(np.abs(sliced_w2_costs(X, Y, theta) - ref)) <= 1e-12


def test_d1_sliced_w2_equals_exact_1d_ot():
    rng = _ot_rng(8)
    X, Y = rng.normal(size=(5, 1)), rng.normal(2.0, 1.0, size=(5, 1))
    ref = min(np.mean((X[:, 0] - Y[list(p), 0]) ** 2) for p in itertools.permutations(range(5)))
    for theta in (np.array([[1.0]]), np.array([[-1.0], [1.0]])):
        assert abs(sliced_w2_squared(X, Y, theta) - ref) <= 1e-12
        assert abs(sliced_w2_costs(X, Y, theta).sum() - ref) <= 1e-12


def test_sliced_costs_do_not_depend_on_the_direction_chunk_size(monkeypatch):
    agent, experts, theta = _ot_smmotil_problem(43, (30, 17, 44), 23, K=7)
    whole = [sliced_w2_costs(agent, experts[1], theta), sliced_mw2_costs(agent, experts, theta),
             sliced_mw2_squared([agent, *experts], theta)]
    monkeypatch.setattr(smmotil, "_CHUNK", 1)  # one direction per chunk
    monkeypatch.setattr(smmotil, "_BLOCK", 1)  # one segment per block
    chunked = [sliced_w2_costs(agent, experts[1], theta), sliced_mw2_costs(agent, experts, theta),
               sliced_mw2_squared([agent, *experts], theta)]
    assert max(np.max(np.abs(a - b)) for a, b in zip(whole, chunked)) <= 1e-14


def test_agent_equal_to_single_expert_gets_zero_cost():
    X, _, theta = _ot_problem(9, 25, 25)
    assert np.max(sliced_w2_costs(X, X, theta)) == 0.0
    assert np.max(sliced_mw2_costs(X, [X], theta, part="tuple")) == 0.0
    assert np.max(sliced_mw2_costs(X, [X], theta, part="agent")) == 0.0
    # three copies: the barycenter (x + x + x) / 3 rounds, so zero up to float rounding squared
    assert np.max(barycenter_w2_costs(X, [X, X, X], theta)) <= 1e-30


@pytest.mark.parametrize("m", [30, 45])
def test_costs_are_permutation_equivariant_in_agent_time_order(m):
    X, Y, theta = _ot_problem(10, 30, m)
    experts = [Y, _ot_rng(11).normal(size=(m, 3))]
    perm = _ot_rng(12).permutation(30)
    for f in (lambda A: sliced_w2_costs(A, Y, theta),
              lambda A: sliced_mw2_costs(A, experts, theta, part="tuple"),
              lambda A: sliced_mw2_costs(A, experts, theta, part="agent")):
        assert np.max(np.abs(f(X[perm]) - f(X)[perm])) <= 1e-15


# ---- Sec. 3.1: concatenate and subsample ------------------------------------------------
def test_concatenate_and_subsample_draws_distinct_pool_rows():
    rng = _ot_rng(14)
    demos = [rng.normal(size=(T, 2)) for T in (7, 12, 5)]
    s = concatenate_and_subsample(demos, 20, _ot_rng(15))
    hits = (s[:, None, :] == np.concatenate(demos)[None, :, :]).all(axis=2)  # (20, 24)
    assert s.shape == (20, 2)
    assert np.all(hits.sum(axis=1) == 1)  # each drawn row is one pool row
    assert len(set(np.argmax(hits, axis=1))) == 20  # no pool row twice


def test_concatenate_and_subsample_with_replacement_may_exceed_pool():
    s = concatenate_and_subsample([np.zeros((3, 2)), np.ones((2, 2))], 50, _ot_rng(16), replace=True)
    assert s.shape == (50, 2)
    assert 0 < s[:, 0].sum() < 50


def test_concatenate_and_subsample_is_rng_choice_of_the_pool():
    demos = [np.arange(8.0).reshape(4, 2), 10 + np.arange(6.0).reshape(3, 2)]
    s = concatenate_and_subsample(demos, 5, _ot_rng(17))
    assert np.array_equal(s, np.concatenate(demos)[_ot_rng(17).choice(7, size=5, replace=False)])


# ---- Eq. (3): one-dimensional multi-marginal W2 ------------------------------------------
def test_barycentric_cost_equals_half_weighted_pairwise_squares():
    rng = _ot_rng(17)
    x, lam = rng.normal(size=(10, 4)), rng.dirichlet(np.ones(4))
    pair = 0.5 * np.einsum("i,j,nij->n", lam, lam, (x[:, :, None] - x[:, None, :]) ** 2)
    assert np.max(np.abs(barycentric_cost(x, lam) - pair)) <= 1e-14


def test_barycentric_cost_is_agent_factor_term_plus_expert_spread():
    rng = _ot_rng(44)
    x, lam = rng.normal(size=(10, 4)), rng.dirichlet(np.ones(4))
    b = x[:, 1:] @ lam[1:] / (1 - lam[0])
    ref = lam[0] * (1 - lam[0]) * (x[:, 0] - b) ** 2 + ((x[:, 1:] - b[:, None]) ** 2) @ lam[1:]
    assert np.max(np.abs(barycentric_cost(x, lam) - ref)) <= 1e-14


@pytest.mark.parametrize("sizes", [(2, 2), (3, 2), (2, 3, 4), (4, 4, 4), (3, 4, 2)])
@pytest.mark.parametrize("uniform", [True, False])
def test_comonotone_multimarginal_cost_equals_exact_lp(sizes, uniform):
    rng = _ot_rng(sum(sizes) + 10 * uniform)
    values = [rng.normal(size=n) for n in sizes]
    lam = np.full(len(sizes), 1 / len(sizes)) if uniform else rng.dirichlet(np.ones(len(sizes)))
    ref = _ot_lp(values, [np.full(n, 1 / n) for n in sizes], lambda t: barycentric_cost(t, lam))
    assert abs(multimarginal_cost(values, lam) - ref) <= 1e-9


@pytest.mark.parametrize("sizes", [(9, 9, 9), (5, 8, 13, 3)])
def test_multimarginal_cost_equals_half_weighted_pairwise_pot_w2(sizes):
    ot = _ot_pot()
    rng = _ot_rng(18)
    values = [rng.normal(p, 1.0, size=n) for p, n in enumerate(sizes)]
    lam = rng.dirichlet(np.ones(len(sizes)))
    ref = 0.5 * sum(lam[i] * lam[j] * ot.emd2_1d(values[i], values[j])
                    for i in range(len(sizes)) for j in range(len(sizes)))
    assert abs(multimarginal_cost(values, lam) - ref) <= 1e-10


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_mw2_1d_costs_equal_common_quantile_grid_oracle(part):
    rng = _ot_rng(45)
    u, xs = rng.normal(size=6), [rng.normal(size=4), rng.normal(size=3)]
    lam = np.array([0.2, 0.5, 0.3])
    assert np.max(np.abs(mw2_1d_costs([u, *xs], lam, part) - _ot_grid_oracle(u, xs, lam, part, 12))) <= 1e-14


def test_mw2_1d_costs_rows_are_independent_problems():
    rng = _ot_rng(46)
    V = [rng.normal(size=(3, n)) for n in (5, 4, 7)]
    rows = np.array([mw2_1d_costs([v[k] for v in V]) for k in range(3)])
    assert np.max(np.abs(mw2_1d_costs(V) - rows)) <= 1e-15


# ---- Eq. (4): sliced multi-marginal SMW² ------------------------------------------------
@pytest.mark.parametrize("lengths", [(20, 20, 20), (20, 11, 31)])
def test_sliced_mw2_squared_equals_half_weighted_pairwise_pot_sw2(lengths):
    ot = _ot_pot()
    agent, experts, theta = _ot_smmotil_problem(21, lengths)
    measures = [agent, *experts]
    lam = _ot_rng(22).dirichlet(np.ones(len(measures)))
    ref = 0.5 * sum(lam[i] * lam[j] * ot.sliced_wasserstein_distance(measures[i], measures[j],
                                                                      projections=theta.T, p=2) ** 2
                    for i in range(len(measures)) for j in range(len(measures)))
    assert abs(sliced_mw2_squared(measures, theta, lam) - ref) <= 1e-10


# ---- Eq. (6): SMMOTIL per-state costs ---------------------------------------------------
@pytest.mark.parametrize("lengths, n", [((30,) * 5, 30), ((30, 17, 44), 30), ((25,) * 4, 13)])
@pytest.mark.parametrize("uniform", [True, False])
def test_sum_of_tuple_costs_equals_pot_pairwise_smw2(lengths, n, uniform):
    ot = _ot_pot()
    agent, experts, theta = _ot_smmotil_problem(19, lengths, n)
    lam = np.full(len(lengths) + 1, 1 / (len(lengths) + 1)) if uniform else \
        _ot_rng(20).dirichlet(np.ones(len(lengths) + 1))
    C = sliced_mw2_costs(agent, experts, theta, None if uniform else lam, part="tuple")
    mus = [agent, *experts]
    ref = 0.5 * sum(lam[i] * lam[j] * ot.sliced_wasserstein_distance(mus[i], mus[j], projections=theta.T, p=2) ** 2
                    for i in range(len(mus)) for j in range(len(mus)))
    assert C.shape == (n,) and np.all(C >= 0)
    assert abs(C.sum() - ref) <= 1e-12


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_unequal_length_costs_equal_common_quantile_grid_oracle(part):
    # lengths 6 (agent), 4, 3: every quantile function is constant on the 12 cells of width 1/12
    agent, experts, theta = _ot_smmotil_problem(32, (4, 3), 6)
    lam = np.array([0.2, 0.5, 0.3])
    ref = np.mean([_ot_grid_oracle(theta[k] @ agent.T, [theta[k] @ e.T for e in experts], lam, part, 12)
                   for k in range(theta.shape[0])], axis=0)
    assert np.max(np.abs(sliced_mw2_costs(agent, experts, theta, lam, part) - ref)) <= 1e-14


def test_two_measure_tuple_costs_are_quarter_of_sliced_w2_costs():
    agent, experts, theta = _ot_smmotil_problem(28, (26,), 19)
    # two measures, lambda = (1/2, 1/2): c = lambda_0 lambda_1 (u - x)^2, same coupling as SW2
    C = sliced_mw2_costs(agent, experts, theta)
    assert np.max(np.abs(C - 0.25 * sliced_w2_costs(agent, experts[0], theta))) <= 1e-15


def test_uniform_agent_factor_is_p_over_p_plus_one_squared():
    agent, experts, theta = _ot_smmotil_problem(29, (15,) * 5)
    ratio = sliced_mw2_costs(agent, experts, theta, part="agent") / barycenter_w2_costs(agent, experts, theta)
    assert np.max(np.abs(ratio - 5 / 36)) <= 1e-12


# ---- Sec. 3.2: the barycenter identity and the agent-free term ---------------------------
@pytest.mark.parametrize("lengths, n", [((30, 30, 30, 30), 30), ((30, 17, 44), 23)])
def test_barycenter_costs_equal_pot_plan_to_quantile_averaged_barycenter(lengths, n):
    ot = _ot_pot()
    agent, experts, theta = _ot_smmotil_problem(26, lengths, n)
    lam = _ot_rng(27).dirichlet(np.ones(len(lengths) + 1))
    omega = lam[1:] / (1 - lam[0])
    cums = [np.arange(1, T + 1) / T for T in lengths]
    q = np.unique(np.concatenate(cums))  # merged expert breakpoints
    w, ranks = np.diff(q, prepend=0.0), [np.searchsorted(c, q) for c in cums]
    b = sum(o * np.sort(theta @ e.T, axis=1)[:, r] for o, e, r in zip(omega, experts, ranks))  # (K, L)
    u = theta @ agent.T
    ref = np.mean([(ot.emd_1d(u[k], b[k], np.full(n, 1 / n), w) * (u[k][:, None] - b[k][None]) ** 2).sum(1)
                   for k in range(theta.shape[0])], axis=0)
    assert np.max(np.abs(barycenter_w2_costs(agent, experts, theta, lam) - ref)) <= 1e-12


@pytest.mark.parametrize("lengths, n", [((30, 30, 30), 30), ((30, 17, 44), 23)])
@pytest.mark.parametrize("uniform", [True, False])
def test_smw2_minus_agent_factor_times_sw2_to_barycenter_does_not_depend_on_agent(lengths, n, uniform):
    agent, experts, theta = _ot_smmotil_problem(23, lengths, n)
    other = _ot_rng(24).normal(2.0, 0.5, size=agent.shape)
    lam = np.full(len(lengths) + 1, 1 / (len(lengths) + 1)) if uniform else \
        _ot_rng(25).dirichlet(np.ones(len(lengths) + 1))
    total = [sliced_mw2_squared([a, *experts], theta, lam) for a in (agent, other)]
    rest = [t - lam[0] * (1 - lam[0]) * barycenter_w2_costs(a, experts, theta, lam).sum()
            for t, a in zip(total, (agent, other))]
    assert abs(rest[0] - rest[1]) <= 1e-12
    assert abs(total[0] - total[1]) > 0.1  # the agent part genuinely changed


def test_agent_free_term_is_weighted_sw2_of_experts_to_barycenter():
    agent, experts, theta = _ot_smmotil_problem(47, (20, 20, 20), 20)
    K = theta.shape[0]
    bary = np.mean([np.sort(theta @ e.T, axis=1) for e in experts], axis=0)  # (K, T) equal lengths
    spread = np.mean([sum(np.mean((np.sort(theta @ e.T, axis=1)[k] - bary[k]) ** 2) for e in experts)
                      for k in range(K)]) / 4  # sum_p λ_p W2²(μ_p, ν̄), λ_p = 1/4
    rest = sliced_mw2_squared([agent, *experts], theta) - 3 / 16 * barycenter_w2_costs(agent, experts, theta).sum()
    assert abs(rest - spread) <= 1e-12


# ---- Sec. 3.3: costs to rewards, standardisation, the reward function --------------------
def test_cost_to_reward_is_alpha_exp_minus_beta_n_cost():
    c = np.array([0.0, 0.005, 0.05])
    r = cost_to_reward(c, n=200, alpha=2.0, beta=0.5)
    assert np.max(np.abs(r - 2.0 * np.exp(-0.5 * 200 * c))) <= 1e-15
    assert r[0] == 2.0 and np.all(np.diff(r) < 0)


def test_cost_to_reward_negative_is_minus_n_cost():
    c = np.array([0.0, 0.005, 0.05])
    assert np.array_equal(cost_to_reward(c, 200, alpha=2.0, beta=0.5, transform="negative"), -200 * c)


def test_cost_to_reward_defaults_are_documented_constants():
    assert (smmotil.REWARD_ALPHA, smmotil.REWARD_BETA, smmotil.STD_FLOOR) == (1.0, 1.0, 1e-6)
    assert cost_to_reward(np.array([0.01]), n=100)[0] == pytest.approx(np.exp(-1.0), abs=1e-15)


def test_cost_to_reward_beta_zero_is_constant_control():
    assert np.array_equal(cost_to_reward(np.array([0.0, 3.0]), n=10, beta=0.0), np.array([1.0, 1.0]))


def test_standardizer_gives_zero_mean_unit_std_on_pooled_experts():
    rng = _ot_rng(30)
    demos = [rng.normal(5.0, 3.0, size=(40, 3)), rng.normal(-2.0, 0.1, size=(70, 3))]
    z = Standardizer.fit(demos).transform(np.concatenate(demos))
    assert np.max(np.abs(z.mean(axis=0))) <= 1e-12
    assert np.max(np.abs(z.std(axis=0) - 1.0)) <= 1e-12


def test_standardizer_floors_constant_coordinate():
    s = Standardizer.fit([np.column_stack([np.arange(5.0), np.full(5, 2.0)])])
    assert np.array_equal(s.std, [np.sqrt(2.0), smmotil.STD_FLOOR])
    z = s.transform(np.array([[2.0, 2.5]]))
    assert z[0, 0] == 0.0 and z[0, 1] == pytest.approx(0.5 / smmotil.STD_FLOOR, rel=1e-12)


def _ot_demos(seed=50, lengths=(40, 35, 40)):
    rng = _ot_rng(seed)
    return [rng.normal(3.0 + p, 2.0, size=(T, 4)) for p, T in enumerate(lengths)]


@pytest.mark.parametrize("method, part, exact", [("scotil", "agent", False), ("scotil", "agent", True),
                                                 ("smmotil", "agent", False), ("smmotil", "tuple", False)])
def test_reward_fn_is_the_documented_composition(method, part, exact):
    demos, agent = _ot_demos(), _ot_rng(51).normal(3.0, 3.0, size=(25, 4))
    fn = imitation_reward_fn(method, demos, _ot_rng(52), n_directions=7, alpha=2.0, beta=0.5,
                             smmotil_part=part, scotil_atoms=60, scotil_exact_pool=exact)
    rng, pool = _ot_rng(52), np.concatenate(demos)
    mean, std = pool.mean(axis=0), pool.std(axis=0)  # the experts' pooled statistics
    experts = [(d - mean) / std for d in demos]
    target = np.concatenate(experts)
    if method == "scotil" and not exact:
        target = target[rng.choice(len(target), size=60, replace=False)]
    for episode in range(2):
        x = (agent[episode:] - mean) / std
        theta = sample_directions(7, 4, rng)
        if method == "scotil":
            costs = sliced_w2_costs(x, target, theta)
        elif part == "agent":
            costs = barycenter_w2_costs(x, experts, theta)
        else:
            costs = sliced_mw2_costs(x, experts, theta) * 16 / 3  # / κ, κ = (1/4)(3/4)
        ref = 2.0 * np.exp(-0.5 * len(x) * costs)
        assert np.max(np.abs(fn(agent[episode:]) - ref)) <= 1e-12


def test_reward_fn_uses_expert_statistics_so_a_shifted_agent_earns_less():
    demos = _ot_demos()
    agent = demos[0]
    for method in ("scotil", "smmotil"):
        near = imitation_reward_fn(method, demos, _ot_rng(53), scotil_atoms=100)(agent)
        far = imitation_reward_fn(method, demos, _ot_rng(53), scotil_atoms=100)(agent + 5.0)  # same directions
        assert far.mean() < 0.5 * near.mean()


def test_reward_fn_rewards_follow_the_agent_time_order():
    demos = _ot_demos(lengths=(200, 200, 200))
    agent = demos[1].copy()
    agent[17] += 40.0  # one state far from every expert
    for method in ("scotil", "smmotil"):
        r = imitation_reward_fn(method, demos, _ot_rng(54))(agent)
        assert r.shape == (200,) and int(np.argmin(r)) == 17 and r[17] < 0.5 * np.median(r)


def test_reward_fn_defaults_are_the_paper_values():
    demos, agent = _ot_demos(lengths=(100, 100, 100)), _ot_rng(57).normal(3.0, 2.0, size=(30, 4))
    for method in ("scotil", "smmotil"):
        ours = imitation_reward_fn(method, demos, _ot_rng(58))(agent)
        paper = imitation_reward_fn(method, demos, _ot_rng(58), n_directions=50, scotil_atoms=200)(agent)
        assert np.array_equal(ours, paper)


def test_reward_fn_negative_transform_is_minus_n_cost():
    demos, agent = _ot_demos(), _ot_rng(59).normal(3.0, 2.0, size=(30, 4))
    for method in ("scotil", "smmotil"):
        exp = imitation_reward_fn(method, demos, _ot_rng(60), scotil_atoms=100)(agent)  # α = β = 1
        neg = imitation_reward_fn(method, demos, _ot_rng(60), scotil_atoms=100, transform="negative")(agent)
        assert np.max(np.abs(neg - np.log(exp))) <= 1e-12 and np.all(neg <= 0)


def test_standardizer_transforms_a_single_state():
    s = Standardizer.fit(_ot_demos())
    state = _ot_rng(61).normal(size=4)
    assert np.array_equal(s.transform(state), s.transform(state[None])[0])


def test_reward_fn_is_deterministic_given_the_seed_and_fresh_per_call():
    demos, agent = _ot_demos(), _ot_rng(55).normal(3.0, 2.0, size=(30, 4))
    a = imitation_reward_fn("scotil", demos, _ot_rng(56), scotil_atoms=80)
    b = imitation_reward_fn("scotil", demos, _ot_rng(56), scotil_atoms=80)
    first, again = a(agent), a(agent)
    assert np.array_equal(first, b(agent))
    assert not np.array_equal(first, again)  # new directions each episode


# ---- Bad input: one table for the module (call, exception, message) ---------------------
_OT_X = np.zeros((4, 3))
_OT_TH = np.eye(3)
_OT_DEMOS = [np.ones((5, 3)), np.zeros((4, 3))]
_OT_BAD = [
    (lambda: sliced_w2_costs(_OT_X, np.zeros((4, 2)), _OT_TH), ValueError, r"expert must have shape \(m, 3\).*\(4, 2\)"),
    (lambda: sliced_w2_costs(_OT_X, _OT_X, np.eye(2)), ValueError, r"agent must have shape \(n, 2\).*\(4, 3\)"),
    (lambda: sliced_w2_costs(np.zeros((0, 3)), _OT_X, _OT_TH), ValueError, r"agent must have shape.*\(0, 3\)"),
    (lambda: sliced_w2_costs(_OT_X, np.zeros(3), _OT_TH), ValueError, r"expert must have shape.*\(3,\)"),
    (lambda: sliced_w2_costs(np.full((4, 3), np.nan), _OT_X, _OT_TH), ValueError, r"agent must contain only finite.*12"),
    (lambda: sliced_w2_squared(_OT_X, np.full((4, 3), -np.inf), _OT_TH), ValueError, r"expert must contain only finite"),
    (lambda: sliced_w2_costs(np.full((4, 3), 1e200), _OT_X, _OT_TH), ValueError,
     r"agent must have max \|entry\| \* sqrt\(d\) <= 1e\+150.*standardise.*got 1\.7\d*e\+200"),
    (lambda: sliced_w2_squared(_OT_X, np.full((4, 3), -1e200), _OT_TH), ValueError, r"expert must have max \|entry\| \* sqrt"),
    (lambda: sliced_mw2_costs(_OT_X, [np.full((4, 3), 1e200)], _OT_TH), ValueError, r"experts\[0\] must have max \|entry\| \* sqrt"),
    (lambda: sliced_mw2_costs(_OT_X, [np.zeros((4, 2))], _OT_TH), ValueError, r"experts\[0\] must have shape \(T_p, 3\)"),
    (lambda: sliced_mw2_squared([np.zeros((4, 2))] * 2, _OT_TH), ValueError, r"measures\[0\] must have shape \(T_p, 3\)"),
    (lambda: sliced_mw2_squared([_OT_X, np.full((4, 3), 1e200)], _OT_TH), ValueError, r"measures\[1\] must have max \|entry\| \* sqrt"),
    (lambda: w2_1d_costs(np.full(3, 1e151), np.zeros(3)), ValueError, r"x must have max \|entry\| <= 1e\+150"),
    (lambda: sliced_w2_costs(_OT_X, _OT_X, np.diag([1.0, 2.0, 1.0])), ValueError, r"theta rows must be unit vectors.*norm 2\.0"),
    (lambda: sliced_w2_costs(_OT_X, _OT_X, np.zeros((0, 3))), ValueError, r"theta must have shape \(K, d\)"),
    (lambda: sliced_w2_costs(_OT_X.astype(complex), _OT_X, _OT_TH), TypeError, r"agent must be an array of real.*complex"),
    (lambda: sliced_w2_costs(_OT_X.astype(bool), _OT_X, _OT_TH), TypeError, r"agent must be an array of real.*bool"),
    (lambda: sample_directions(0, 3, _ot_rng(0)), ValueError, r"K must be >= 1, got 0"),
    (lambda: sample_directions(2.5, 3, _ot_rng(0)), TypeError, r"K must be an integer, got float 2.5"),
    (lambda: sample_directions(True, 3, _ot_rng(0)), TypeError, r"K must be an integer, got bool"),
    (lambda: sample_directions(3, 0, _ot_rng(0)), ValueError, r"d must be >= 1, got 0"),
    (lambda: sample_directions(3, 3, 0), TypeError, r"rng must be a numpy.random.Generator, got int"),
    (lambda: sliced_mw2_costs(_OT_X, [], _OT_TH), ValueError, r"experts must be a list of at least 1"),
    (lambda: sliced_mw2_costs(_OT_X, _OT_X, _OT_TH), ValueError, r"experts must be a list"),
    (lambda: sliced_mw2_costs(_OT_X, [_OT_X, np.zeros((4, 2))], _OT_TH), ValueError, r"experts\[1\] must have shape \(T_p, 3\)"),
    (lambda: sliced_mw2_costs(_OT_X, [_OT_X], _OT_TH, weights=[0.5, 0.6]), ValueError, r"weights must be >= 0 and sum to 1.*1\.1"),
    (lambda: sliced_mw2_costs(_OT_X, [_OT_X], _OT_TH, weights=[1.5, -0.5]), ValueError, r"weights must be >= 0.*-0\.5"),
    (lambda: sliced_mw2_costs(_OT_X, [_OT_X], _OT_TH, weights=[1.0]), ValueError, r"weights must have shape \(2,\).*\(1,\)"),
    (lambda: sliced_mw2_costs(_OT_X, [_OT_X], _OT_TH, part="expert"), ValueError, r"part must be one of \['tuple', 'agent'\].*'expert'"),
    (lambda: sliced_mw2_costs(_OT_X, [_OT_X], _OT_TH, [1.0, 0.0], "agent"), ValueError, r"weights\[0\].*must be < 1.*1\.0"),
    (lambda: barycenter_w2_costs(_OT_X, [_OT_X], _OT_TH, [1.0, 0.0]), ValueError, r"weights\[0\].*must be < 1"),
    (lambda: sliced_mw2_squared([_OT_X], _OT_TH), ValueError, r"measures must be a list of at least 2"),
    (lambda: sliced_mw2_squared([_OT_X, _OT_X], _OT_TH, [0.3, 0.3]), ValueError, r"weights must be >= 0 and sum to 1"),
    (lambda: multimarginal_cost([np.zeros(3), np.zeros(0)]), ValueError, r"measures\[1\] must have shape \(n_p,\) or \(K, n_p\).*\(0,\)"),
    (lambda: multimarginal_cost(np.zeros((2, 3))), ValueError, r"measures must be a list of at least 2"),
    (lambda: mw2_1d_costs([np.zeros((2, 3)), np.zeros((3, 3))]), ValueError, r"measures\[1\] must have the leading shape \(2,\)"),
    (lambda: mw2_1d_costs([np.zeros(3), np.zeros(3)], part="all"), ValueError, r"part must be one of"),
    (lambda: barycentric_cost(np.zeros(3), [0.5, 0.5]), ValueError, r"weights must have shape \(3,\)"),
    (lambda: barycentric_cost(np.zeros((0, 3)), [0.5, 0.5]), ValueError, r"points must have shape \(\.\.\., M\)"),
    (lambda: barycentric_cost(np.float64(1.0), [1.0]), ValueError, r"points must have shape \(\.\.\., M\)"),
    (lambda: w2_1d_costs(np.zeros((2, 2, 2)), np.zeros(2)), ValueError, r"x must have shape \(n,\) or \(K, n\)"),
    (lambda: w2_1d_costs(np.zeros(3), np.zeros((1, 3))), ValueError, r"y must have shape \(m,\) with"),
    (lambda: cost_to_reward(np.zeros((2, 2)), 4), ValueError, r"costs must have shape \(n_states,\)"),
    (lambda: w2_1d_costs(np.zeros(3), np.zeros(2), x_weights=[0.5, 0.5]), ValueError, r"x_weights must have shape \(3,\)"),
    (lambda: w2_1d_costs(np.zeros(3), np.zeros(2), y_weights=[0.5, 0.6]), ValueError, r"y_weights must be >= 0 and sum to 1"),
    (lambda: w2_1d_costs(np.zeros((2, 3)), np.zeros((3, 3))), ValueError, r"y must have shape \(2, m\).*\(3, 3\)"),
    (lambda: w2_1d_costs(np.zeros((2, 3)), np.zeros(3)), ValueError, r"y must have shape \(2, m\).*\(3,\)"),
    (lambda: concatenate_and_subsample([], 3, _ot_rng(0)), ValueError, r"demonstrations must be a list of at least 1"),
    (lambda: concatenate_and_subsample([np.zeros(3)], 3, _ot_rng(0)), ValueError, r"demonstrations\[0\] must have shape \(T_p, d\)"),
    (lambda: concatenate_and_subsample([_OT_X], 0, _ot_rng(0)), ValueError, r"n_atoms must be >= 1, got 0"),
    (lambda: concatenate_and_subsample([_OT_X], 2, None), TypeError, r"rng must be a numpy.random.Generator, got NoneType"),
    (lambda: concatenate_and_subsample([_OT_X, np.zeros((2, 2))], 3, _ot_rng(0)), ValueError, r"demonstrations\[1\] must have shape \(T_p, 3\)"),
    (lambda: concatenate_and_subsample([_OT_X], 5, _ot_rng(0)), ValueError, r"n_atoms must be <= the pooled number of states 4.*got 5"),
    (lambda: concatenate_and_subsample([_OT_X], 2, _ot_rng(0), replace=1), TypeError, r"replace must be a bool, got int 1"),
    (lambda: cost_to_reward(np.array([-1e-3]), 10), ValueError, r"costs must be >= 0.*-0\.001"),
    (lambda: cost_to_reward(np.array([np.nan]), 10), ValueError, r"costs must contain only finite"),
    (lambda: cost_to_reward(np.array([0.1]), 10, alpha=0.0), ValueError, r"alpha must be finite and > 0, got 0\.0"),
    (lambda: cost_to_reward(np.array([0.1]), 10, beta=-1.0), ValueError, r"beta must be finite and >= 0, got -1\.0"),
    (lambda: cost_to_reward(np.array([0.1]), 10, beta=np.inf), ValueError, r"beta must be finite"),
    (lambda: cost_to_reward(np.array([0.1]), 10, alpha=True), TypeError, r"alpha must be a real number, got bool"),
    (lambda: cost_to_reward(np.array([0.1]), 0), ValueError, r"n must be >= 1, got 0"),
    (lambda: cost_to_reward(np.array([0.1]), 10, transform="linear"), ValueError, r"transform must be one of \['exp', 'negative'\]"),
    (lambda: Standardizer.fit([]), ValueError, r"demonstrations must be a list of at least 1"),
    (lambda: Standardizer.fit([_OT_X]).transform(np.zeros((2, 2))), ValueError, r"states must have shape \(n, 3\).*\(2, 2\)"),
    (lambda: imitation_reward_fn("pwil", _OT_DEMOS, _ot_rng(0)), ValueError, r"method must be one of \['scotil', 'smmotil'\], got 'pwil'"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS[0], _ot_rng(0)), ValueError, r"demonstrations must be a list"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, 0), TypeError, r"rng must be a numpy.random.Generator"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), n_directions=0), ValueError, r"n_directions must be >= 1"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), alpha=-1.0), ValueError, r"alpha must be finite and > 0"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), transform="log"), ValueError, r"transform must be one of"),
    (lambda: imitation_reward_fn("smmotil", _OT_DEMOS, _ot_rng(0), smmotil_part="all"), ValueError,
     r"smmotil_part must be one of \['agent', 'tuple'\], got 'all'"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), scotil_atoms=2.0), TypeError, r"scotil_atoms must be an integer"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), scotil_atoms=10), ValueError,
     r"scotil_atoms must be <= the 9 pooled expert states, got 10"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), scotil_exact_pool="no"), TypeError,
     r"scotil_exact_pool must be a bool, got str 'no'"),
    (lambda: imitation_reward_fn("scotil", _OT_DEMOS, _ot_rng(0), scotil_atoms=9)(np.zeros((3, 2))), ValueError,
     r"next_observations must have shape \(n, 3\).*\(3, 2\)"),
]


@pytest.mark.parametrize("call, exc, match", _OT_BAD)
def test_bad_input_raises_error_naming_argument_expected_and_given(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


