"""Tests of smmotil.py: every identity the paper claims, checked by a number.

Each test names the paper equation or section it checks: ``test_eq5_...`` is Eq. (5),
``test_sec3_1_...`` Sec. 3.1 (the paper map is in smmotil.py's docstring); the rows of the
input-check tables carry it in their id, ``[eq5-agent-18]``. So a failing test names the
equation whose function broke. Needs numpy and pytest only; the oracles, POT (``import ot``)
and SciPy, are optional: without them their tests skip with the reason. Run beside
smmotil.py with ``python -m pytest test_smmotil.py``.

Grading a copy. ``SMMOTIL_UNDER_TEST=/path/to/student/smmotil.py python -m pytest test_smmotil.py``
runs these tests against that file instead of the smmotil.py next to this one.
"""

import importlib.util
import itertools
import os
import re
import sys
import warnings

import numpy as np
import pytest

if os.environ.get("SMMOTIL_UNDER_TEST"):  # grade another copy: import it under the name smmotil
    _path = os.environ["SMMOTIL_UNDER_TEST"]
    if not os.path.isfile(_path):
        raise FileNotFoundError(f"SMMOTIL_UNDER_TEST={_path!r} is not a file")
    _spec = importlib.util.spec_from_file_location("smmotil", _path)
    smmotil = importlib.util.module_from_spec(_spec)
    sys.modules["smmotil"] = smmotil
    _spec.loader.exec_module(smmotil)
else:
    import smmotil
from smmotil import (  # noqa: E402  (after the choice of file above)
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
def test_eq1_sample_directions_are_unit_and_isotropic():
    theta = sample_directions(20000, 3, _ot_rng(13))
    assert np.max(np.abs(np.linalg.norm(theta, axis=1) - 1.0)) <= 1e-15
    # E[theta theta^T] = I / d for the uniform law on the sphere; 20000 draws: sd ~ 0.002
    assert np.max(np.abs(theta.T @ theta / 20000 - np.eye(3) / 3)) <= 0.01


def test_eq1_magnitude_bound_is_inclusive_and_scaled_by_sqrt_d_for_states_only():
    theta = np.eye(4)
    assert sliced_w2_squared(np.full((2, 4), 5e149), np.zeros((2, 4)), theta) == pytest.approx(2.5e299, rel=1e-12)
    with pytest.raises(ValueError, match=r"\bagent\b"):
        sliced_w2_squared(np.full((2, 4), 5.1e149), np.zeros((2, 4)), theta)
    assert w2_1d_costs(np.full(4, 1e150), np.zeros(4)).sum() == pytest.approx(1e300, rel=1e-12)


# ---- Eq. (2): 1D W2² per atom ------------------------------------------------------------
def test_eq2_1d_costs_sum_equals_pot_emd2_1d_per_direction():
    ot = _ot_pot()
    X, Y, theta = _ot_problem(3, 33, 47)
    u, v = theta @ X.T, theta @ Y.T  # (K, n), (K, m)
    ref = np.array([ot.emd2_1d(u[k], v[k]) for k in range(theta.shape[0])])
    assert np.max(np.abs(w2_1d_costs(u, v).sum(axis=1) - ref)) <= 1e-10


def test_eq2_weighted_1d_costs_sum_equals_pot_emd2_1d():
    ot = _ot_pot()
    rng = _ot_rng(4)
    x, y = rng.normal(size=(6, 9)), rng.normal(size=(6, 5))
    a, b = rng.dirichlet(np.ones(9)), rng.dirichlet(np.ones(5))
    ref = np.array([ot.emd2_1d(x[k], y[k], a, b) for k in range(6)])
    assert np.max(np.abs(w2_1d_costs(x, y, a, b).sum(axis=1) - ref)) <= 1e-10


@pytest.mark.parametrize("weighted", [False, True])
def test_eq2_1d_per_atom_costs_equal_rows_of_pot_monotone_plan(weighted):
    ot = _ot_pot()
    rng = _ot_rng(5)
    x, y = rng.normal(size=11), rng.normal(size=7)
    a = rng.dirichlet(np.ones(11)) if weighted else np.full(11, 1 / 11)
    b = rng.dirichlet(np.ones(7)) if weighted else np.full(7, 1 / 7)
    G = ot.emd_1d(x, y, a, b)  # (n, m) unique optimal plan (distinct atoms, strictly convex cost)
    ours = w2_1d_costs(x, y, a, b) if weighted else w2_1d_costs(x, y)
    assert np.max(np.abs(ours - (G * (x[:, None] - y[None, :]) ** 2).sum(axis=1))) <= 1e-12


def test_eq2_1d_costs_with_one_weight_vector_take_the_other_uniform():
    ot = _ot_pot()
    rng = _ot_rng(41)
    x, y, b = rng.normal(size=(3, 8)), rng.normal(size=(3, 5)), rng.dirichlet(np.ones(5))
    ref = [(ot.emd_1d(x[k], y[k], np.full(8, 1 / 8), b) * (x[k][:, None] - y[k]) ** 2).sum(1) for k in range(3)]
    assert np.max(np.abs(w2_1d_costs(x, y, None, b) - np.array(ref))) <= 1e-12


def test_eq2_1d_costs_keep_the_shape_of_x():
    assert w2_1d_costs(np.arange(5.0), np.zeros(3)).shape == (5,)
    assert mw2_1d_costs([np.arange(5.0), np.zeros(3)]).shape == (5,)
    assert isinstance(multimarginal_cost([np.arange(5.0), np.zeros(3)]), float)
    assert multimarginal_cost([np.zeros((2, 5)), np.ones((2, 3))]).shape == (2,)


def test_eq2_1d_costs_with_only_x_weights_take_y_uniform():
    ot = _ot_pot()
    rng = _ot_rng(48)
    x, y, a = rng.normal(size=6), rng.normal(size=4), rng.dirichlet(np.ones(6))
    ref = (ot.emd_1d(x, y, a, np.full(4, 0.25)) * (x[:, None] - y) ** 2).sum(1)
    assert np.max(np.abs(w2_1d_costs(x, y, a) - ref)) <= 1e-12


def test_eq2_zero_weight_atoms_get_zero_cost():
    x, y = np.array([0.0, 1.0, 2.0, 5.0]), np.array([0.5, 1.5])
    c = w2_1d_costs(x, y, np.array([0.5, 0.5, 0.0, 0.0]), np.array([0.5, 0.5]))
    assert c.shape == (4,) and np.array_equal(c[2:], [0.0, 0.0]) and c.sum() == pytest.approx(0.25, abs=1e-15)


def test_eq2_weighted_1d_costs_sum_equals_exact_lp():
    rng = _ot_rng(6)
    x, y = rng.normal(size=4), rng.normal(size=3)
    a, b = rng.dirichlet(np.ones(4)), rng.dirichlet(np.ones(3))
    ref = _ot_lp([x, y], [a, b], lambda t: (t[..., 0] - t[..., 1]) ** 2)
    assert abs(w2_1d_costs(x, y, a, b).sum() - ref) <= 1e-9


def test_eq2_equal_size_1d_costs_sum_equals_bruteforce_over_permutations():
    rng = _ot_rng(7)
    x, y = rng.normal(size=6), rng.normal(size=6)
    ref = min(np.mean((x - y[list(p)]) ** 2) for p in itertools.permutations(range(6)))
    assert abs(w2_1d_costs(x, y).sum() - ref) <= 1e-12


def test_eq2_unequal_size_1d_costs_equal_common_quantile_grid_oracle():
    rng = _ot_rng(42)
    x, y = rng.normal(size=6), rng.normal(size=4)
    ref = _ot_grid_oracle(x, [y], np.array([0.5, 0.5]), "tuple", 12) * 4  # ¼(x − y)² per tuple
    assert np.max(np.abs(w2_1d_costs(x, y) - ref)) <= 1e-14


# ---- Eq. (1) Monte Carlo, Eq. (5): sliced W2² and the SCOTIL per-state cost --------------
@pytest.mark.parametrize("n, m", [(40, 40), (37, 61), (200, 1000)])
def test_eq1_sliced_w2_squared_equals_pot_sliced_distance_squared(n, m):
    ot = _ot_pot()
    X, Y, theta = _ot_problem(1, n, m)
    ref = ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2) ** 2
    assert abs(sliced_w2_squared(X, Y, theta) - ref) <= 1e-10


@pytest.mark.parametrize("n, m", [(30, 30), (23, 50)])
def test_eq5_sum_of_sliced_w2_costs_equals_pot_sw2_squared(n, m):
    ot = _ot_pot()
    X, Y, theta = _ot_problem(2, n, m)
    c = sliced_w2_costs(X, Y, theta)
    assert c.shape == (n,) and np.all(c >= 0)
    assert abs(c.sum() - ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2) ** 2) <= 1e-12


@pytest.mark.parametrize("m", [33, 47])
def test_eq5_sliced_w2_costs_equal_direction_mean_of_pot_plan_rows(m):
    ot = _ot_pot()
    X, Y, theta = _ot_problem(31, 33, m)
    u, v = theta @ X.T, theta @ Y.T
    ref = np.mean([(ot.emd_1d(u[k], v[k]) * (u[k][:, None] - v[k][None, :]) ** 2).sum(axis=1)
                   for k in range(theta.shape[0])], axis=0)
    assert np.max(np.abs(sliced_w2_costs(X, Y, theta) - ref)) <= 1e-12


def test_eq1_eq5_d1_sliced_w2_equals_exact_1d_ot():
    rng = _ot_rng(8)
    X, Y = rng.normal(size=(5, 1)), rng.normal(2.0, 1.0, size=(5, 1))
    ref = min(np.mean((X[:, 0] - Y[list(p), 0]) ** 2) for p in itertools.permutations(range(5)))
    for theta in (np.array([[1.0]]), np.array([[-1.0], [1.0]])):
        assert abs(sliced_w2_squared(X, Y, theta) - ref) <= 1e-12
        assert abs(sliced_w2_costs(X, Y, theta).sum() - ref) <= 1e-12


def test_eq5_eq6_sliced_costs_do_not_depend_on_the_direction_chunk_size(monkeypatch):
    agent, experts, theta = _ot_smmotil_problem(43, (30, 17, 44), 23, K=7)
    whole = [sliced_w2_costs(agent, experts[1], theta), sliced_mw2_costs(agent, experts, theta),
             sliced_mw2_squared([agent, *experts], theta)]
    monkeypatch.setattr(smmotil, "_CHUNK", 1)  # one direction per chunk
    chunked = [sliced_w2_costs(agent, experts[1], theta), sliced_mw2_costs(agent, experts, theta),
               sliced_mw2_squared([agent, *experts], theta)]
    assert max(np.max(np.abs(a - b)) for a, b in zip(whole, chunked)) <= 1e-14


def test_eq5_eq6_agent_equal_to_single_expert_gets_zero_cost():
    X, _, theta = _ot_problem(9, 25, 25)
    assert np.max(sliced_w2_costs(X, X, theta)) == 0.0
    assert np.max(sliced_mw2_costs(X, [X], theta, part="tuple")) == 0.0
    assert np.max(sliced_mw2_costs(X, [X], theta, part="agent")) == 0.0
    # three copies: the barycenter (x + x + x) / 3 rounds, so zero up to float rounding squared
    assert np.max(barycenter_w2_costs(X, [X, X, X], theta)) <= 1e-30


@pytest.mark.parametrize("m", [30, 45])
def test_eq5_eq6_costs_are_permutation_equivariant_in_agent_time_order(m):
    X, Y, theta = _ot_problem(10, 30, m)
    experts = [Y, _ot_rng(11).normal(size=(m, 3))]
    perm = _ot_rng(12).permutation(30)
    for f in (lambda A: sliced_w2_costs(A, Y, theta),
              lambda A: sliced_mw2_costs(A, experts, theta, part="tuple"),
              lambda A: sliced_mw2_costs(A, experts, theta, part="agent")):
        assert np.max(np.abs(f(X[perm]) - f(X)[perm])) <= 1e-15


# ---- Sec. 3.1: concatenate and subsample ------------------------------------------------
def test_sec3_1_concatenate_and_subsample_draws_distinct_pool_rows():
    rng = _ot_rng(14)
    demos = [rng.normal(size=(T, 2)) for T in (7, 12, 5)]
    s = concatenate_and_subsample(demos, 20, _ot_rng(15))
    hits = (s[:, None, :] == np.concatenate(demos)[None, :, :]).all(axis=2)  # (20, 24)
    assert s.shape == (20, 2)
    assert np.all(hits.sum(axis=1) == 1)  # each drawn row is one pool row
    assert len(set(np.argmax(hits, axis=1))) == 20  # no pool row twice


def test_sec3_1_concatenate_and_subsample_with_replacement_may_exceed_pool():
    s = concatenate_and_subsample([np.zeros((3, 2)), np.ones((2, 2))], 50, _ot_rng(16), replace=True)
    assert s.shape == (50, 2)
    assert 0 < s[:, 0].sum() < 50


def test_sec3_1_concatenate_and_subsample_is_rng_choice_of_the_pool():
    demos = [np.arange(8.0).reshape(4, 2), 10 + np.arange(6.0).reshape(3, 2)]
    s = concatenate_and_subsample(demos, 5, _ot_rng(17))
    assert np.array_equal(s, np.concatenate(demos)[_ot_rng(17).choice(7, size=5, replace=False)])


# ---- Eq. (3): one-dimensional multi-marginal W2 ------------------------------------------
def test_eq3_barycentric_cost_equals_half_weighted_pairwise_squares():
    rng = _ot_rng(17)
    x, lam = rng.normal(size=(10, 4)), rng.dirichlet(np.ones(4))
    pair = 0.5 * np.einsum("i,j,nij->n", lam, lam, (x[:, :, None] - x[:, None, :]) ** 2)
    assert np.max(np.abs(barycentric_cost(x, lam) - pair)) <= 1e-14


def test_eq3_barycentric_cost_is_agent_factor_term_plus_expert_spread():
    rng = _ot_rng(44)
    x, lam = rng.normal(size=(10, 4)), rng.dirichlet(np.ones(4))
    b = x[:, 1:] @ lam[1:] / (1 - lam[0])
    ref = lam[0] * (1 - lam[0]) * (x[:, 0] - b) ** 2 + ((x[:, 1:] - b[:, None]) ** 2) @ lam[1:]
    assert np.max(np.abs(barycentric_cost(x, lam) - ref)) <= 1e-14


@pytest.mark.parametrize("sizes", [(2, 2), (3, 2), (2, 3, 4), (4, 4, 4), (3, 4, 2)])
@pytest.mark.parametrize("uniform", [True, False])
def test_eq3_comonotone_multimarginal_cost_equals_exact_lp(sizes, uniform):
    rng = _ot_rng(sum(sizes) + 10 * uniform)
    values = [rng.normal(size=n) for n in sizes]
    lam = np.full(len(sizes), 1 / len(sizes)) if uniform else rng.dirichlet(np.ones(len(sizes)))
    ref = _ot_lp(values, [np.full(n, 1 / n) for n in sizes], lambda t: barycentric_cost(t, lam))
    assert abs(multimarginal_cost(values, lam) - ref) <= 1e-9


@pytest.mark.parametrize("sizes", [(9, 9, 9), (5, 8, 13, 3)])
def test_eq3_multimarginal_cost_equals_half_weighted_pairwise_pot_w2(sizes):
    ot = _ot_pot()
    rng = _ot_rng(18)
    values = [rng.normal(p, 1.0, size=n) for p, n in enumerate(sizes)]
    lam = rng.dirichlet(np.ones(len(sizes)))
    ref = 0.5 * sum(lam[i] * lam[j] * ot.emd2_1d(values[i], values[j])
                    for i in range(len(sizes)) for j in range(len(sizes)))
    assert abs(multimarginal_cost(values, lam) - ref) <= 1e-10


@pytest.mark.parametrize("part", ["tuple", "agent"])
def test_eq3_mw2_1d_costs_equal_common_quantile_grid_oracle(part):
    rng = _ot_rng(45)
    u, xs = rng.normal(size=6), [rng.normal(size=4), rng.normal(size=3)]
    lam = np.array([0.2, 0.5, 0.3])
    assert np.max(np.abs(mw2_1d_costs([u, *xs], lam, part) - _ot_grid_oracle(u, xs, lam, part, 12))) <= 1e-14


def test_eq3_mw2_1d_costs_rows_are_independent_problems():
    rng = _ot_rng(46)
    V = [rng.normal(size=(3, n)) for n in (5, 4, 7)]
    rows = np.array([mw2_1d_costs([v[k] for v in V]) for k in range(3)])
    assert np.max(np.abs(mw2_1d_costs(V) - rows)) <= 1e-15


# ---- Eq. (4): sliced multi-marginal SMW² ------------------------------------------------
@pytest.mark.parametrize("lengths", [(20, 20, 20), (20, 11, 31)])
def test_eq4_sliced_mw2_squared_equals_half_weighted_pairwise_pot_sw2(lengths):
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
def test_eq6_sum_of_tuple_costs_equals_pot_pairwise_smw2(lengths, n, uniform):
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
def test_eq6_unequal_length_costs_equal_common_quantile_grid_oracle(part):
    # lengths 6 (agent), 4, 3: every quantile function is constant on the 12 cells of width 1/12
    agent, experts, theta = _ot_smmotil_problem(32, (4, 3), 6)
    lam = np.array([0.2, 0.5, 0.3])
    ref = np.mean([_ot_grid_oracle(theta[k] @ agent.T, [theta[k] @ e.T for e in experts], lam, part, 12)
                   for k in range(theta.shape[0])], axis=0)
    assert np.max(np.abs(sliced_mw2_costs(agent, experts, theta, lam, part) - ref)) <= 1e-14


def test_eq5_eq6_two_measure_tuple_costs_are_quarter_of_sliced_w2_costs():
    agent, experts, theta = _ot_smmotil_problem(28, (26,), 19)
    # two measures, lambda = (1/2, 1/2): c = lambda_0 lambda_1 (u - x)^2, same coupling as SW2
    C = sliced_mw2_costs(agent, experts, theta)
    assert np.max(np.abs(C - 0.25 * sliced_w2_costs(agent, experts[0], theta))) <= 1e-15


def test_eq6_uniform_agent_factor_is_p_over_p_plus_one_squared():
    agent, experts, theta = _ot_smmotil_problem(29, (15,) * 5)
    ratio = sliced_mw2_costs(agent, experts, theta, part="agent") / barycenter_w2_costs(agent, experts, theta)
    assert np.max(np.abs(ratio - 5 / 36)) <= 1e-12


# ---- Sec. 3.2: the barycenter identity and the agent-free term ---------------------------
@pytest.mark.parametrize("lengths, n", [((30, 30, 30, 30), 30), ((30, 17, 44), 23)])
def test_sec3_2_barycenter_costs_equal_pot_plan_to_quantile_averaged_barycenter(lengths, n):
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
def test_sec3_2_smw2_minus_agent_factor_times_sw2_to_barycenter_does_not_depend_on_agent(lengths, n, uniform):
    agent, experts, theta = _ot_smmotil_problem(23, lengths, n)
    other = _ot_rng(24).normal(2.0, 0.5, size=agent.shape)
    lam = np.full(len(lengths) + 1, 1 / (len(lengths) + 1)) if uniform else \
        _ot_rng(25).dirichlet(np.ones(len(lengths) + 1))
    total = [sliced_mw2_squared([a, *experts], theta, lam) for a in (agent, other)]
    rest = [t - lam[0] * (1 - lam[0]) * barycenter_w2_costs(a, experts, theta, lam).sum()
            for t, a in zip(total, (agent, other))]
    assert abs(rest[0] - rest[1]) <= 1e-12
    assert abs(total[0] - total[1]) > 0.1  # the agent part genuinely changed


def test_sec3_2_agent_free_term_is_weighted_sw2_of_experts_to_barycenter():
    agent, experts, theta = _ot_smmotil_problem(47, (20, 20, 20), 20)
    K = theta.shape[0]
    bary = np.mean([np.sort(theta @ e.T, axis=1) for e in experts], axis=0)  # (K, T) equal lengths
    spread = np.mean([sum(np.mean((np.sort(theta @ e.T, axis=1)[k] - bary[k]) ** 2) for e in experts)
                      for k in range(K)]) / 4  # sum_p λ_p W2²(μ_p, ν̄), λ_p = 1/4
    rest = sliced_mw2_squared([agent, *experts], theta) - 3 / 16 * barycenter_w2_costs(agent, experts, theta).sum()
    assert abs(rest - spread) <= 1e-12


# ---- Sec. 3.3: costs to rewards, standardisation, the reward function --------------------
def test_sec3_3_cost_to_reward_is_alpha_exp_minus_beta_n_cost():
    c = np.array([0.0, 0.005, 0.05])
    r = cost_to_reward(c, n=200, alpha=2.0, beta=0.5)
    assert np.max(np.abs(r - 2.0 * np.exp(-0.5 * 200 * c))) <= 1e-15
    assert r[0] == 2.0 and np.all(np.diff(r) < 0)


def test_sec3_3_cost_to_reward_negative_is_minus_n_cost():
    c = np.array([0.0, 0.005, 0.05])
    assert np.array_equal(cost_to_reward(c, 200, alpha=2.0, beta=0.5, transform="negative"), -200 * c)


def test_sec3_3_cost_to_reward_defaults_are_documented_constants():
    assert (smmotil.REWARD_ALPHA, smmotil.REWARD_BETA, smmotil.STD_FLOOR) == (1.0, 1.0, 1e-6)
    assert cost_to_reward(np.array([0.01]), n=100)[0] == pytest.approx(np.exp(-1.0), abs=1e-15)


def test_sec3_3_cost_to_reward_beta_zero_is_constant_control():
    assert np.array_equal(cost_to_reward(np.array([0.0, 3.0]), n=10, beta=0.0), np.array([1.0, 1.0]))
    assert np.array_equal(cost_to_reward(np.array([0.5]), n=1, transform="negative"), [-0.5])  # one atom


def test_sec3_3_standardizer_gives_zero_mean_unit_std_on_pooled_experts():
    rng = _ot_rng(30)
    demos = [rng.normal(5.0, 3.0, size=(40, 3)), rng.normal(-2.0, 0.1, size=(70, 3))]
    z = Standardizer.fit(demos).transform(np.concatenate(demos))
    assert np.max(np.abs(z.mean(axis=0))) <= 1e-12
    assert np.max(np.abs(z.std(axis=0) - 1.0)) <= 1e-12


def test_sec3_3_standardizer_floors_constant_coordinate():
    s = Standardizer.fit([np.column_stack([np.arange(5.0), np.full(5, 2.0)])])
    assert np.array_equal(s.std, [np.sqrt(2.0), smmotil.STD_FLOOR])
    z = s.transform(np.array([[2.0, 2.5]]))
    assert z[0, 0] == 0.0 and z[0, 1] == pytest.approx(0.5 / smmotil.STD_FLOOR, rel=1e-12)


def _ot_demos(seed=50, lengths=(40, 35, 40)):
    rng = _ot_rng(seed)
    return [rng.normal(3.0 + p, 2.0, size=(T, 4)) for p, T in enumerate(lengths)]


@pytest.mark.parametrize("method, part, exact", [("scotil", "agent", False), ("scotil", "agent", True),
                                                 ("smmotil", "agent", False), ("smmotil", "tuple", False)])
def test_sec3_3_reward_fn_is_the_documented_composition(method, part, exact):
    demos, agent = _ot_demos(), _ot_rng(51).normal(3.0, 3.0, size=(25, 4))
    fn = imitation_reward_fn(method, demos, _ot_rng(52), n_directions=7, alpha=2.0, beta=0.5,
                             smmotil_part=part, scotil_atoms=60, scotil_exact_pool=exact)
    pool = np.concatenate(demos)
    mean, std = pool.mean(axis=0), pool.std(axis=0)  # the experts' pooled statistics
    experts = [(d - mean) / std for d in demos]
    target = np.concatenate(experts)
    if method == "scotil" and not exact:  # the subsample comes from the builder's rng
        target = target[_ot_rng(52).choice(len(target), size=60, replace=False)]
    calls = _ot_rng(53)
    for episode in range(2):
        x = (agent[episode:] - mean) / std
        theta = sample_directions(7, 4, _ot_rng(100 + episode))  # the directions come from the call's rng
        if method == "scotil":
            costs = sliced_w2_costs(x, target, theta)
        elif part == "agent":
            costs = barycenter_w2_costs(x, experts, theta)
        else:
            costs = sliced_mw2_costs(x, experts, theta) * 16 / 3  # / κ, κ = (1/4)(3/4)
        ref = 2.0 * np.exp(-0.5 * len(x) * costs)
        assert np.max(np.abs(fn(agent[episode:], 100 + episode) - ref)) <= 1e-12
        assert np.max(np.abs(fn(agent[episode:], calls) - ref)) > 0  # another rng, other directions


def test_sec3_3_reward_fn_uses_expert_statistics_so_a_shifted_agent_earns_less():
    demos = _ot_demos()
    agent = demos[0]
    for method in ("scotil", "smmotil"):
        fn = imitation_reward_fn(method, demos, _ot_rng(53), scotil_atoms=100)
        assert fn(agent + 5.0, 7).mean() < 0.5 * fn(agent, 7).mean()  # same directions


def test_sec3_3_reward_fn_rewards_follow_the_agent_time_order():
    demos = _ot_demos(lengths=(200, 200, 200))
    agent = demos[1].copy()
    agent[17] += 40.0  # one state far from every expert
    for method in ("scotil", "smmotil"):
        r = imitation_reward_fn(method, demos, _ot_rng(54))(agent, _ot_rng(55))
        assert r.shape == (200,) and int(np.argmin(r)) == 17 and r[17] < 0.5 * np.median(r)


def test_sec3_3_reward_fn_defaults_are_the_paper_values():
    demos, agent = _ot_demos(lengths=(100, 100, 100)), _ot_rng(57).normal(3.0, 2.0, size=(30, 4))
    for method in ("scotil", "smmotil"):
        ours = imitation_reward_fn(method, demos, _ot_rng(58))(agent, 1)
        paper = imitation_reward_fn(method, demos, _ot_rng(58), n_directions=50, scotil_atoms=200)(agent, 1)
        assert np.array_equal(ours, paper)
        assert not np.array_equal(ours, imitation_reward_fn(method, demos, _ot_rng(58), n_directions=49,
                                                            scotil_atoms=200)(agent, 1))


def test_sec3_3_reward_fn_negative_transform_is_minus_n_cost():
    demos, agent = _ot_demos(), _ot_rng(59).normal(3.0, 2.0, size=(30, 4))
    for method in ("scotil", "smmotil"):
        exp = imitation_reward_fn(method, demos, _ot_rng(60), scotil_atoms=100)(agent, 2)  # α = β = 1
        neg = imitation_reward_fn(method, demos, _ot_rng(60), scotil_atoms=100, transform="negative")(agent, 2)
        assert np.max(np.abs(neg - np.log(exp))) <= 1e-12 and np.all(neg <= 0)


def test_sec3_3_standardizer_transforms_a_single_state():
    s = Standardizer.fit(_ot_demos())
    state = _ot_rng(61).normal(size=4)
    assert np.array_equal(s.transform(state), s.transform(state[None])[0])


def test_sec3_3_reward_fn_draws_fresh_directions_from_a_generator_and_repeats_a_seed():
    demos, agent = _ot_demos(), _ot_rng(55).normal(3.0, 2.0, size=(30, 4))
    a = imitation_reward_fn("scotil", demos, _ot_rng(56), scotil_atoms=80)
    b = imitation_reward_fn("scotil", demos, 56, scotil_atoms=80)  # the same subsample from a seed
    calls = _ot_rng(3)
    first, again = a(agent, calls), a(agent, calls)
    assert not np.array_equal(first, again)  # a Generator advances: new directions each episode
    assert np.array_equal(first, b(agent, _ot_rng(3)))
    assert np.array_equal(a(agent, 3), b(agent, np.random.SeedSequence(3)))  # a seed repeats its draws


@pytest.mark.parametrize("method", ["scotil", "smmotil"])
def test_sec3_3_reward_fn_rewards_do_not_depend_on_other_calls(method):
    # the reward function owns no random state: an evaluation scoring episodes with its own
    # stream between two training episodes cannot change the training rewards
    demos, agent = _ot_demos(), _ot_rng(62).normal(3.0, 2.0, size=(30, 4))
    fn = imitation_reward_fn(method, demos, _ot_rng(63), scotil_atoms=80)
    alone = [fn(agent, rng) for rng in np.random.SeedSequence(5).spawn(2)]
    interleaved = []
    for rng in np.random.SeedSequence(5).spawn(2):
        interleaved.append(fn(agent, rng))
        fn(agent[:10] + 1.0, _ot_rng(64))  # somebody else's call in between
        fn(agent, 9)
    assert all(np.array_equal(a, b) for a, b in zip(alone, interleaved))


def test_sec3_3_reward_fn_leaves_out_a_coordinate_constant_in_every_expert_with_a_warning():
    demos = [np.column_stack([d, np.full(len(d), 0.5)]) for d in _ot_demos()]  # coordinate 4 constant
    agent = demos[0].copy()
    agent[:, 4] += 0.01
    for method in ("scotil", "smmotil"):
        with pytest.warns(UserWarning, match=r"\b4\b"):
            fn = imitation_reward_fn(method, demos, _ot_rng(65), scotil_atoms=80)
        reduced = imitation_reward_fn(method, [d[:, :4] for d in demos], _ot_rng(65), scotil_atoms=80)
        r = fn(agent, 6)
        assert np.array_equal(r, reduced(agent[:, :4], 6))  # the same rewards as without the coordinate
        assert np.array_equal(r, fn(demos[0], 6)) and r.min() > 0.0  # not a silent 0 for 0.01 off
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning when every coordinate varies
        imitation_reward_fn("smmotil", _ot_demos(), 0)


def test_sec3_3_standardizer_refuses_a_std_that_is_not_positive():
    assert np.array_equal(Standardizer(np.zeros(2), np.array([1.0, 2.0])).transform([[1.0, 1.0]]), [[1.0, 0.5]])
    for std in (np.array([1.0, -1.0]), np.array([1.0, 0.0])):
        with pytest.raises(ValueError, match=r"\bstd\b"):
            Standardizer(np.zeros(2), std)


# ---- Conventions every public function follows ---------------------------------------------
def test_eq1_rng_takes_what_default_rng_takes_and_a_seed_gives_the_same_numbers():
    ref = sample_directions(5, 4, np.random.default_rng(3))
    for rng in (3, np.int64(3), np.random.SeedSequence(3), np.random.PCG64(3), np.random.default_rng(3)):
        assert np.array_equal(sample_directions(5, 4, rng), ref)
    assert sample_directions(5, 4, None).shape == (5, 4)
    assert abs(sample_directions(1, 1, 0)[0, 0]) == 1.0  # the smallest sizes, K = d = 1
    demos = _ot_demos()
    assert np.array_equal(concatenate_and_subsample(demos, 9, 0), concatenate_and_subsample(demos, 9, _ot_rng(0)))


def test_eq3_eq4_eq5_eq6_float32_inputs_give_the_float64_results_of_the_same_values():
    agent, experts, theta = _ot_smmotil_problem(66, (20, 15), 12)
    a32, e32, t32 = agent.astype(np.float32), [e.astype(np.float32) for e in experts], theta.astype(np.float32)
    a64, e64 = a32.astype(np.float64), [e.astype(np.float64) for e in e32]
    assert np.array_equal(sliced_w2_costs(a32, e32[0], theta), sliced_w2_costs(a64, e64[0], theta))
    assert np.array_equal(sliced_mw2_costs(a32, e32, theta), sliced_mw2_costs(a64, e64, theta))
    assert sliced_mw2_squared([a32, *e32], theta) == sliced_mw2_squared([a64, *e64], theta)
    lam32 = np.array([0.2, 0.3, 0.5], dtype=np.float32)
    assert np.array_equal(mw2_1d_costs([a32[:, 0], e32[0][:, 0], e32[1][:, 0]], lam32),
                          mw2_1d_costs([a64[:, 0], e64[0][:, 0], e64[1][:, 0]], lam32.astype(np.float64)))
    # float32 directions: unit vectors to float32 precision only, accepted, float32-close results
    assert np.abs(np.linalg.norm(t32.astype(np.float64), axis=1) - 1).max() > 1e-9
    ref = sliced_mw2_costs(a64, e64, theta)
    assert np.max(np.abs(sliced_mw2_costs(a64, e64, t32) - ref)) <= 1e-5 * np.max(ref)
    fn = imitation_reward_fn("smmotil", [e.astype(np.float32) for e in _ot_demos()], 0)
    assert np.array_equal(fn(_ot_demos()[0].astype(np.float32), 1), fn(_ot_demos()[0].astype(np.float32).astype(float), 1))


def test_eq1_theta_tolerance_follows_its_dtype():
    theta = sample_directions(4, 3, 0)
    off = theta * (1 + 1e-6)  # |norm - 1| = 1e-6: within float32 rounding, not float64
    assert sliced_w2_squared(_ot_rng(1).normal(size=(5, 3)), np.zeros((4, 3)), off.astype(np.float32)) > 0
    with pytest.raises(ValueError, match=r"\btheta\b"):
        sliced_w2_squared(np.zeros((5, 3)), np.zeros((4, 3)), off)
    with pytest.raises(ValueError, match=r"\btheta\b"):
        sliced_w2_squared(np.zeros((5, 3)), np.zeros((4, 3)), (theta * (1 + 1e-3)).astype(np.float32))


def test_eq5_swapped_K_and_d_are_blamed_on_theta():
    agent = np.zeros((6, 4))
    with pytest.raises(ValueError, match=r"\btheta\b") as info:
        sliced_w2_costs(agent, agent, sample_directions(4, 50, 0))
    assert "agent" not in str(info.value)


@pytest.mark.parametrize("call, name", [
    (lambda X: imitation_reward_fn("scotil", X, 0, scotil_atoms=5), "demonstrations"),
    (lambda X: concatenate_and_subsample(X, 5, 0), "demonstrations"),
    (lambda X: Standardizer.fit(X), "demonstrations"),
    (lambda X: sliced_mw2_costs(X, X, np.eye(3)), "experts"),
    (lambda X: sliced_mw2_squared(X, np.eye(3)), "measures"),
], ids=["sec3_3-reward_fn", "sec3_1-concatenate", "sec3_3-standardizer", "eq6-sliced_mw2_costs", "eq4-sliced_mw2_squared"])
def test_one_trajectory_where_a_list_is_expected_asks_to_wrap_it_in_a_list(call, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b") as info:
        call(_ot_rng(67).normal(size=(40, 3)))
    message = str(info.value)
    assert "\n" not in message and "list" in message and f"[{name}]" in message


def test_eq4_eq6_sec3_a_stack_of_trajectories_is_accepted_as_their_list_everywhere():
    agent, experts, theta = _ot_smmotil_problem(49, (12, 12, 12), 9)
    stack = np.stack(experts)  # (P, T, d)
    assert np.array_equal(sliced_mw2_costs(agent, stack, theta), sliced_mw2_costs(agent, experts, theta))
    assert np.array_equal(barycenter_w2_costs(agent, stack, theta), barycenter_w2_costs(agent, experts, theta))
    assert sliced_mw2_squared(stack, theta) == sliced_mw2_squared(experts, theta)
    assert np.array_equal(concatenate_and_subsample(stack, 7, 1), concatenate_and_subsample(experts, 7, 1))
    assert np.array_equal(Standardizer.fit(stack).std, Standardizer.fit(experts).std)
    assert np.array_equal(imitation_reward_fn("scotil", stack, 2, scotil_atoms=20)(agent, 3),
                          imitation_reward_fn("scotil", experts, 2, scotil_atoms=20)(agent, 3))


@pytest.mark.parametrize("call, name", [
    (lambda: sliced_w2_squared([[0.0, 0.0], [1.0]], np.zeros((3, 2)), np.eye(2)), "agent"),
    (lambda: sliced_w2_costs(np.zeros((3, 2)), [[0.0, 0.0], [1.0]], np.eye(2)), "expert"),
    (lambda: sliced_w2_costs(np.zeros((3, 2)), np.zeros((3, 2)), [[1.0, 0.0], [1.0]]), "theta"),
    (lambda: sliced_mw2_costs(np.zeros((3, 2)), [[[0.0, 0.0], [1.0]]], np.eye(2)), "experts[0]"),
    (lambda: w2_1d_costs([[0.0, 1.0], [1.0]], np.zeros(2)), "x"),
    (lambda: mw2_1d_costs([np.zeros(2), [[0.0, 1.0], [1.0]]]), "measures[1]"),
    (lambda: cost_to_reward([[0.1], [0.1, 0.2]], 2), "costs"),
], ids=["eq1-agent", "eq5-expert", "eq5-theta", "eq6-experts", "eq2-x", "eq3-measures", "sec3_3-costs"])
def test_a_ragged_list_is_named_not_left_to_numpy(call, name):
    with pytest.raises(ValueError, match=rf"{re.escape(name)}") as info:
        call()
    assert "inhomogeneous" not in str(info.value)


# ---- Eq. (1): the law of the directions, not only their second moment ----------------------
def test_eq1_one_coordinate_of_the_directions_is_uniform_on_minus_one_one_for_d3():
    # Archimedes: on S^2 each coordinate is uniform on [-1, 1]. Kolmogorov-Smirnov statistic
    # D = sup |F_N - F|; under the uniform law P(sqrt(N) D > 1.95) ~ 0.001 (Kolmogorov).
    N = 20000
    theta = sample_directions(N, 3, _ot_rng(68))
    for j in range(3):
        u = (np.sort(theta[:, j]) + 1) / 2  # F(x) = (x + 1) / 2 at the sorted draws
        D = max(np.max(np.arange(1, N + 1) / N - u), np.max(u - np.arange(N) / N))
        assert np.sqrt(N) * D <= 1.95, f"Eq. (1): coordinate {j} is not uniform on [-1, 1]"


@pytest.mark.parametrize("d", [3, 4])
def test_eq1_fourth_moment_of_the_directions_is_that_of_the_sphere(d):
    # E sum_i theta_i^4 = 3 / (d + 2) on the sphere; signed axes give 1, normalised cube draws
    # about 0.54 for d = 3. Tolerance: 5 Monte Carlo standard errors.
    N = 20000
    s4 = np.sum(sample_directions(N, d, _ot_rng(69 + d)) ** 4, axis=1)  # (N,)
    assert abs(s4.mean() - 3 / (d + 2)) <= 5 * s4.std() / np.sqrt(N)


def test_eq1_sliced_w2_with_our_directions_estimates_what_pot_estimates_with_its_own():
    ot = _ot_pot()
    rng = _ot_rng(71)
    X, Y = rng.normal(size=(200, 3)), rng.normal(size=(200, 3)) * [3.0, 0.1, 0.1]  # anisotropic
    L = 4000
    theta = sample_directions(L, 3, rng)
    per_direction = w2_1d_costs(theta @ X.T, theta @ Y.T).sum(axis=1)  # (L,) W2² along each θ
    ours = sliced_w2_squared(X, Y, theta)
    assert abs(ours - per_direction.mean()) <= 1e-12
    theirs = ot.sliced_wasserstein_distance(X, Y, n_projections=L, p=2, seed=np.random.RandomState(72)) ** 2
    # two independent Monte Carlo estimates of the same SW2²: 5 standard errors of their difference
    assert abs(ours - theirs) <= 5 * np.sqrt(2 / L) * per_direction.std()


# ---- Messages say what was expected and what was given, on one line ------------------------
_LONG = "s" * 60
_SAID = [  # (equation, call, exception, what the message must show, what it must not dump)
    ("eq3", lambda: barycentric_cost(np.zeros((0, 3)), [0.5, 0.5]), ValueError, ["(..., M)", "(0, 3)"], []),
    ("sec3_3", lambda: Standardizer(np.zeros((2, 2)), np.ones(2)), ValueError, ["(d,)", "(2, 2)"], []),
    ("sec3_3", lambda: Standardizer(np.zeros(2), np.ones(3)), ValueError, ["(2,)", "(3,)"], []),
    ("sec3_3", lambda: Standardizer.fit([_ot_demos()[0]]).transform(np.zeros((2, 2))), ValueError, ["(n, 4)", "(2, 2)"], []),
    ("sec3_3", lambda: imitation_reward_fn("smmotil", _ot_demos(), 0)(np.zeros((3, 2)), 0), ValueError,
     ["(n, 4)", "(3, 2)"], []),
    ("sec3_3", lambda: cost_to_reward(np.zeros((2, 2)), 4), ValueError, ["(n_states,)", "(2, 2)"], []),
    ("eq1", lambda: sample_directions(2.5, 3, 0), TypeError, ["float 2.5"], []),
    ("sec3_1", lambda: concatenate_and_subsample([np.zeros((4, 3))], 2, 0, replace=1), TypeError, ["int 1"], []),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, transform=_LONG), ValueError, ["str"], [_LONG]),
    ("eq1", lambda: sample_directions(np.ones((20, 20)), 3, 0), TypeError, ["ndarray"], ["1."]),
    ("eq1", lambda: sample_directions(np.ones((2, 2)), 3, 0), TypeError, ["ndarray"], ["1."]),  # short, 2 lines
    ("eq1", lambda: sample_directions(3, 3, "seed"), TypeError, ["str 'seed'", "SeedSequence"], []),
    ("eq2", lambda: w2_1d_costs(np.zeros((2, 2, 2)), np.zeros(2)), ValueError, ["(n,) or (K, n)", "(2, 2, 2)"], []),
    ("eq2", lambda: w2_1d_costs(np.zeros(3), np.zeros((1, 3))), ValueError, ["(m,)", "(1, 3)"], []),
    ("eq2", lambda: w2_1d_costs(np.zeros((2, 3)), np.zeros(3)), ValueError, ["(2, m)", "(3,)"], []),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, alpha=0.0), ValueError, ["> 0", "0.0"], [">="]),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, beta=-1.0), ValueError, [">= 0", "-1.0"], []),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, alpha=True), TypeError, ["bool True"], []),
]


@pytest.mark.parametrize("call, exc, shown, hidden", [row[1:] for row in _SAID],
                         ids=[f"{row[0]}-{i}" for i, row in enumerate(_SAID)])
def test_messages_show_the_expected_and_the_given_on_one_line(call, exc, shown, hidden):
    with pytest.raises(exc) as info:
        call()
    message = str(info.value)
    assert "\n" not in message
    assert all(re.search(rf"(?<!\w){re.escape(text)}(?!\w)", message) for text in shown), message
    assert not any(text in message for text in hidden), message


def test_sec3_3_reward_fn_takes_the_smallest_sizes_and_warns_at_the_callers_line():
    demos = _ot_demos()
    assert imitation_reward_fn("scotil", demos, 0, n_directions=1, scotil_atoms=1)(demos[0], 1).shape == (40,)
    with pytest.warns(UserWarning) as record:
        imitation_reward_fn("smmotil", [np.column_stack([d, np.zeros(len(d))]) for d in demos], 0)
    assert os.path.basename(record[0].filename) != "smmotil.py"  # stacklevel: it points at the caller


def test_eq2_eq3_cached_uniform_couplings_are_read_only():
    masses, ranks = smmotil._uniform_segments((3, 4))
    assert not masses.flags.writeable and not any(r.flags.writeable for r in ranks)


# ---- Bad input: each check of the module, its exception type and the argument it names ----
_X = np.zeros((4, 3))
_TH = np.eye(3)
_DEMOS = [np.ones((5, 3)), np.zeros((4, 3))]
_BAD = [  # (equation of the function, call, exception, the argument the message names)
    ("eq1", lambda: sample_directions(0, 3, 0), ValueError, "K"),
    ("eq1", lambda: sample_directions(2.5, 3, 0), TypeError, "K"),
    ("eq1", lambda: sample_directions(True, 3, 0), TypeError, "K"),
    ("eq1", lambda: sample_directions(3, 0, 0), ValueError, "d"),
    ("eq1", lambda: sample_directions(3, 3, True), TypeError, "rng"),
    ("eq1", lambda: sample_directions(3, 3, "seed"), TypeError, "rng"),
    ("eq1", lambda: sample_directions(3, 3, -1), ValueError, "rng"),
    ("eq1", lambda: sliced_w2_squared(_X, np.full((4, 3), -np.inf), _TH), ValueError, "expert"),
    ("eq1", lambda: sliced_w2_squared(_X, np.full((4, 3), -1e200), _TH), ValueError, "expert"),
    ("eq2", lambda: w2_1d_costs(np.full(3, 1e151), np.zeros(3)), ValueError, "x"),
    ("eq2", lambda: w2_1d_costs(np.zeros((2, 2, 2)), np.zeros(2)), ValueError, "x"),
    ("eq2", lambda: w2_1d_costs(np.zeros(3), np.zeros((1, 3))), ValueError, "y"),
    ("eq2", lambda: w2_1d_costs(np.zeros((2, 3)), np.zeros((3, 3))), ValueError, "y"),
    ("eq2", lambda: w2_1d_costs(np.zeros(3), np.zeros(2), x_weights=[0.5, 0.5]), ValueError, "x_weights"),
    ("eq2", lambda: w2_1d_costs(np.zeros(3), np.zeros(2), y_weights=[0.5, 0.6]), ValueError, "y_weights"),
    ("eq2", lambda: w2_1d_costs(np.zeros(3), np.zeros(2), y_weights=[1.5, -0.5]), ValueError, "y_weights"),
    ("eq5", lambda: sliced_w2_costs(_X, np.zeros((4, 2)), _TH), ValueError, "expert"),
    ("eq5", lambda: sliced_w2_costs(_X, _X, np.eye(2)), ValueError, "theta"),
    ("eq5", lambda: sliced_w2_costs(np.zeros((0, 3)), _X, _TH), ValueError, "agent"),
    ("eq5", lambda: sliced_w2_costs(np.zeros(3), _X, _TH), ValueError, "agent"),
    ("eq5", lambda: sliced_w2_costs(np.full((4, 3), np.nan), _X, _TH), ValueError, "agent"),
    ("eq5", lambda: sliced_w2_costs(np.full((4, 3), 1e200), _X, _TH), ValueError, "agent"),
    ("eq5", lambda: sliced_w2_costs(_X, _X, np.diag([1.0, 2.0, 1.0])), ValueError, "theta"),
    ("eq5", lambda: sliced_w2_costs(_X, _X, np.zeros((0, 3))), ValueError, "theta"),
    ("eq5", lambda: sliced_w2_costs(_X.astype(complex), _X, _TH), TypeError, "agent"),
    ("eq5", lambda: sliced_w2_costs(_X.astype(bool), _X, _TH), TypeError, "agent"),
    ("sec3_1", lambda: concatenate_and_subsample([], 3, 0), ValueError, "demonstrations"),
    ("sec3_1", lambda: concatenate_and_subsample({"a": _X}, 3, 0), ValueError, "demonstrations"),
    ("sec3_1", lambda: concatenate_and_subsample([np.zeros(3)], 3, 0), ValueError, r"demonstrations\[0\]"),
    ("sec3_1", lambda: concatenate_and_subsample([_X, np.zeros((2, 2))], 3, 0), ValueError, r"demonstrations\[1\]"),
    ("sec3_1", lambda: concatenate_and_subsample([_X], 0, 0), ValueError, "n_atoms"),
    ("sec3_1", lambda: concatenate_and_subsample([_X], 5, 0), ValueError, "n_atoms"),
    ("sec3_1", lambda: concatenate_and_subsample([_X], 2, [1, -2]), ValueError, "rng"),
    ("sec3_1", lambda: concatenate_and_subsample([_X], 2, object()), TypeError, "rng"),
    ("sec3_1", lambda: concatenate_and_subsample([_X], 2, 0, replace=1), TypeError, "replace"),
    ("eq3", lambda: barycentric_cost(np.zeros(3), [0.5, 0.5]), ValueError, "weights"),
    ("eq3", lambda: barycentric_cost(np.zeros((0, 3)), [0.5, 0.5]), ValueError, "points"),
    ("eq3", lambda: barycentric_cost(np.float64(1.0), [1.0]), ValueError, "points"),
    ("eq3", lambda: multimarginal_cost([np.zeros(3), np.zeros(0)]), ValueError, r"measures\[1\]"),
    ("eq3", lambda: multimarginal_cost(np.zeros(3)), ValueError, "measures"),
    ("eq3", lambda: multimarginal_cost([np.zeros(3)]), ValueError, "measures"),
    ("eq3", lambda: mw2_1d_costs([np.zeros((2, 3)), np.zeros((3, 3))]), ValueError, r"measures\[1\]"),
    ("eq3", lambda: mw2_1d_costs([np.zeros(3), np.zeros(3)], part="all"), ValueError, "part"),
    ("eq3", lambda: mw2_1d_costs([np.zeros(3), np.zeros(3)], [1.0, 0.0], part="agent"), ValueError, r"weights\[0\]"),
    ("eq4", lambda: sliced_mw2_squared([_X], _TH), ValueError, "measures"),
    ("eq4", lambda: sliced_mw2_squared([np.zeros((4, 2))] * 2, _TH), ValueError, "theta"),
    ("eq4", lambda: sliced_mw2_squared([_X, np.zeros((4, 2))], _TH), ValueError, r"measures\[1\]"),
    ("eq4", lambda: sliced_mw2_squared([_X, np.full((4, 3), 1e200)], _TH), ValueError, r"measures\[1\]"),
    ("eq4", lambda: sliced_mw2_squared([_X, _X], _TH, [0.3, 0.3]), ValueError, "weights"),
    ("eq6", lambda: sliced_mw2_costs(_X, [np.full((4, 3), 1e200)], _TH), ValueError, r"experts\[0\]"),
    ("eq6", lambda: sliced_mw2_costs(_X, [], _TH), ValueError, "experts"),
    ("eq6", lambda: sliced_mw2_costs(_X, [_X, np.zeros((4, 2))], _TH), ValueError, r"experts\[1\]"),
    ("eq6", lambda: sliced_mw2_costs(_X, [_X], _TH, weights=[1.0]), ValueError, "weights"),
    ("eq6", lambda: sliced_mw2_costs(_X, [_X], _TH, part="expert"), ValueError, "part"),
    ("sec3_2", lambda: barycenter_w2_costs(_X, [_X], _TH, [1.0, 0.0]), ValueError, r"weights\[0\]"),
    ("sec3_3", lambda: cost_to_reward(np.zeros((2, 2)), 4), ValueError, "costs"),
    ("sec3_3", lambda: cost_to_reward(np.array([-1e-3]), 10), ValueError, "costs"),
    ("sec3_3", lambda: cost_to_reward(np.array([np.nan]), 10), ValueError, "costs"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, alpha=0.0), ValueError, "alpha"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, alpha=True), TypeError, "alpha"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, beta=-1.0), ValueError, "beta"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, beta=np.inf), ValueError, "beta"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, beta="1"), TypeError, "beta"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 0), ValueError, "n"),
    ("sec3_3", lambda: cost_to_reward(np.array([0.1]), 10, transform="linear"), ValueError, "transform"),
    ("sec3_3", lambda: Standardizer(np.zeros((2, 2)), np.ones(2)), ValueError, "mean"),
    ("sec3_3", lambda: Standardizer(np.zeros(2), np.ones(3)), ValueError, "std"),
    ("sec3_3", lambda: Standardizer.fit([_X]).transform(np.zeros((2, 2))), ValueError, "states"),
    ("sec3_3", lambda: imitation_reward_fn("pwil", _DEMOS, 0), ValueError, "method"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, True, scotil_atoms=9), TypeError, "rng"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, n_directions=0), ValueError, "n_directions"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, alpha=-1.0), ValueError, "alpha"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, transform="log"), ValueError, "transform"),
    ("sec3_3", lambda: imitation_reward_fn("smmotil", _DEMOS, 0, smmotil_part="all"), ValueError, "smmotil_part"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, scotil_atoms=2.0), TypeError, "scotil_atoms"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, scotil_atoms=10), ValueError, "scotil_atoms"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, scotil_exact_pool="no"), TypeError, "scotil_exact_pool"),
    ("sec3_3", lambda: imitation_reward_fn("smmotil", [np.ones((5, 3))] * 2, 0), ValueError, "demonstrations"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, scotil_atoms=9)(np.zeros((3, 2)), 0), ValueError,
     "next_observations"),
    ("sec3_3", lambda: imitation_reward_fn("scotil", _DEMOS, 0, scotil_atoms=9)(_X, "x"), TypeError, "rng"),
]


@pytest.mark.parametrize("call, exc, name", [row[1:] for row in _BAD],
                         ids=[f"{row[0]}-{row[3]}-{i}" for i, row in enumerate(_BAD)])
def test_bad_input_raises_the_right_error_naming_the_argument(call, exc, name):
    with pytest.raises(exc, match=rf"(?<![\w\[]){name}(?![\w\]])") as info:
        call()
    assert "\n" not in str(info.value)  # one line, no array repr
