"""Tests of smmotil: every identity the paper claims, checked by a number.

One file, one section per module, in the order a reader meets the paper:
    1. smmotil.py    -- the optimal-transport identities, one header per equation, against
                        POT, exact linear programs and brute force; then the reward function
    2. envs.py       -- agreement with Gymnasium 1.4 step by step, spaces, seeding, bad input
    3. dqn_numpy.py  -- gradient checks, Adam, replay, the Bellman target, determinism, a
                        short training run
    4. reproduce.py  -- the experiment: saved runs, resume, locks, signals, statistics, CLI
    5. benchmarks.py and experiments.ipynb -- the table's structure; the notebook runs

Run (the command CI runs, see README):
    python -m pytest -q --doctest-modules test_smmotil.py smmotil.py envs.py dqn_numpy.py reproduce.py benchmarks.py

The file imports with numpy alone. Tests that need a test-only oracle (Gymnasium, POT,
SciPy's linprog, nbclient, torch) skip with the reason when it is not installed;
.ci/run installs all of them, so nothing is skipped in CI.
"""

import concurrent.futures
import dataclasses
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dqn_numpy as dq
import envs
import reproduce as rp
import smmotil
from envs import CartPole, PAPER_EXPERTS, Pendulum, expert_params, make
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


# =========================================================================================
# 2. envs.py
# =========================================================================================
_ENV_TOL = 1e-9
_ENV_GYM_REASON = "gymnasium is the test-only oracle for the physics (pip install gymnasium)"
# Torques beyond ±2 exercise Gymnasium's actuator clip.
_ENV_WIDE_TORQUES = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


def _env_all_params(name):
    """Agent plus the ten experts of Table 1 for ``name``, as constructor kwargs."""
    experts = PAPER_EXPERTS[name]["experts"]
    out = [dict(PAPER_EXPERTS[name]["agent"])]
    for varied in experts:
        out.extend(expert_params(name, varied))
    return out


def _env_ids(params_list):
    return ["-".join(f"{k}={v}" for k, v in p.items()) for p in params_list]


_ENV_PENDULUM_PARAMS = _env_all_params("Pendulum")
_ENV_CARTPOLE_PARAMS = _env_all_params("CartPole")


# ----------------------------------------------------------------------------------------
# Gymnasium oracles
# ----------------------------------------------------------------------------------------

def _env_old_gym_pendulum_v0_class():
    """Gymnasium's PendulumEnv with its step reordered as gym <= 0.20's Pendulum-v0.

    The angle is integrated with the UNCLIPPED speed, then the speed is clipped. Old gym
    wrote the gravity term as -3g/(2l) sin(θ + π), the same function; it is kept as
    sin(θ) here because rounding θ + π at large unwrapped θ (a spinning rod) moved
    rewards by up to 3e-9 over 200 steps (measured at l = 1, m = 1.2), above the 1e-9
    tolerance, while only the step ORDER is under test.
    """
    from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

    class _OldGymPendulumV0(PendulumEnv):
        def step(self, u):
            th, thdot = self.state
            g, m, l, dt = self.g, self.m, self.l, self.dt
            u = np.clip(u, -self.max_torque, self.max_torque)[0]
            costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
            newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
            newth = th + newthdot * dt
            newthdot = np.clip(newthdot, -self.max_speed, self.max_speed)
            self.state = np.array([newth, newthdot])
            return self._get_obs(), -costs, False, False, {}

    return _OldGymPendulumV0


def _env_gym_pendulum(gym, length, mass, version):
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    raw = PendulumEnv() if version == "v1" else _env_old_gym_pendulum_v0_class()()
    raw.l = length   # PendulumEnv reads l and m on every step: nothing derived to refresh
    raw.m = mass
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def _env_gym_cartpole(gym, length, masscart):
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    raw = CartPoleEnv()
    raw.length = length
    raw.masscart = masscart
    # CartPoleEnv caches these in __init__; without this the assignments above are stale
    raw.total_mass = raw.masspole + raw.masscart
    raw.polemass_length = raw.masspole * raw.length
    return gym.wrappers.TimeLimit(raw, max_episode_steps=200)


def _env_compare_pendulum_episodes(gym, params, version, n_episodes=4):
    """Run both pendulums side by side; return (max state error, speed-clip hits,
    torque-clip hits, max reward error, min reward, steps)."""
    ours = Pendulum(**params, torques=_ENV_WIDE_TORQUES, version=version)
    theirs = _env_gym_pendulum(gym, params["length"], params["mass"], version)
    rng = np.random.default_rng(12345)
    big = (_ENV_WIDE_TORQUES.index(-3.0), _ENV_WIDE_TORQUES.index(3.0))
    worst_state = worst_reward = 0.0
    speed_hits = torque_hits = steps = 0
    min_reward = 0.0
    for episode in range(n_episodes):
        obs, _ = ours.reset(seed=episode)
        their_obs, _ = theirs.reset(seed=episode)
        np.testing.assert_array_equal(ours.state, theirs.unwrapped.state)
        truncated = False
        while not truncated:
            if episode % 2:   # bang-bang energy pumping: drives |θ̇| into the ±8 clip
                action = big[1] if ours.state[1] >= 0 else big[0]
            else:
                action = int(rng.integers(len(_ENV_WIDE_TORQUES)))
            torque_hits += abs(_ENV_WIDE_TORQUES[action]) > 2.0
            obs, reward, terminated, truncated, _ = ours.step(action)
            their_obs, their_reward, their_term, their_trunc, _ = theirs.step(
                np.array([_ENV_WIDE_TORQUES[action]]))
            assert (terminated, truncated) == (their_term, their_trunc)
            assert not terminated
            worst_state = max(worst_state, float(np.max(np.abs(
                np.array(ours.state) - theirs.unwrapped.state))))
            worst_reward = max(worst_reward, abs(reward - float(their_reward)))
            np.testing.assert_allclose(obs, their_obs, atol=1e-6)
            speed_hits += abs(ours.state[1]) == 8.0
            min_reward = min(min_reward, reward)
            steps += 1
    return worst_state, speed_hits, torque_hits, worst_reward, min_reward, steps


def _env_cartpole_policy(state, rng, episode):
    if episode % 2:   # simple linear controller: long episodes, some reach truncation
        x, x_dot, theta, theta_dot = state
        return int(theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0)
    return int(rng.integers(2))


# ----------------------------------------------------------------------------------------
# Agreement with Gymnasium
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("params", _ENV_PENDULUM_PARAMS, ids=_env_ids(_ENV_PENDULUM_PARAMS))
def test_pendulum_v1_matches_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    worst, speed_hits, torque_hits, worst_r, min_r, steps = _env_compare_pendulum_episodes(
        gym, params, "v1")
    assert steps == 4 * 200
    assert worst < _ENV_TOL
    assert worst_r < _ENV_TOL
    assert speed_hits > 0 and torque_hits > 0
    assert min_r >= -16.2736044


@pytest.mark.parametrize("params", _ENV_PENDULUM_PARAMS, ids=_env_ids(_ENV_PENDULUM_PARAMS))
def test_pendulum_v0_matches_old_gym_step_order(params):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    worst, speed_hits, torque_hits, worst_r, _, steps = _env_compare_pendulum_episodes(
        gym, params, "v0")
    assert steps == 4 * 200
    assert worst < _ENV_TOL
    assert worst_r < _ENV_TOL
    assert speed_hits > 0 and torque_hits > 0


def test_pendulum_v0_and_v1_differ_only_when_speed_clip_is_active():
    clipped, free = [], []
    for version in ("v0", "v1"):
        # short rod, full torque: the speed clip is hit within a few steps
        env = Pendulum(length=0.3, version=version)
        env.state = (math.pi, 0.0)
        clipped.append([env.step(4)[0] for _ in range(50)])
        # agent rod, no torque, small swing: |θ̇| stays far below 8
        env = Pendulum(version=version)
        env.state = (0.5, 0.0)
        free.append([env.step(2)[0] for _ in range(200)])
    assert np.max(np.abs(np.array(clipped[0]) - np.array(clipped[1]))) > 0.1
    assert np.max(np.abs(np.array(free[0]) - np.array(free[1]))) == 0.0


@pytest.mark.parametrize("params", _ENV_CARTPOLE_PARAMS, ids=_env_ids(_ENV_CARTPOLE_PARAMS))
def test_cartpole_matches_gymnasium_step_by_step(params):
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours = CartPole(**params)
    theirs = _env_gym_cartpole(gym, params["length"], params["masscart"])
    rng = np.random.default_rng(54321)
    worst = 0.0
    steps = episode = terminations = 0
    while steps < 1200:   # many episodes: reset both and continue until enough steps
        ours.reset(seed=episode)
        theirs.reset(seed=episode)
        np.testing.assert_array_equal(ours.state, theirs.unwrapped.state)
        done = False
        while not done:
            action = _env_cartpole_policy(ours.state, rng, episode)
            obs, reward, terminated, truncated, _ = ours.step(action)
            their_obs, their_reward, their_term, their_trunc, _ = theirs.step(action)
            assert (terminated, truncated) == (their_term, their_trunc)
            assert reward == their_reward == 1.0
            worst = max(worst, float(np.max(np.abs(
                np.array(ours.state) - theirs.unwrapped.state))))
            np.testing.assert_allclose(obs, their_obs, rtol=1e-6, atol=1e-6)
            done = terminated or truncated
            terminations += terminated
            steps += 1
        episode += 1
    assert worst < _ENV_TOL
    assert terminations > 0


def test_cartpole_agent_reaches_truncation_in_comparison_with_gymnasium():
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours = CartPole()
    theirs = _env_gym_cartpole(gym, 0.5, 1.0)
    ours.reset(seed=1)
    theirs.reset(seed=1)
    rng = np.random.default_rng(0)
    flags = []
    for _ in range(200):
        action = _env_cartpole_policy(ours.state, rng, episode=1)
        flags.append((ours.step(action)[2:4], theirs.step(action)[2:4]))
    assert flags[-1] == ((False, True), (False, True))
    assert all(a == b for a, b in flags)


def test_gymnasium_cartpole_ignores_masscart_assigned_after_construction():
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    stale = CartPoleEnv()
    stale.masscart = 0.001   # no recompute of total_mass: Gymnasium's pitfall
    light, agent = CartPole(masscart=0.001), CartPole(masscart=1.0)
    start = (0.01, 0.0, 0.02, 0.0)
    stale.state = np.array(start)
    light.state = agent.state = start
    stale_obs, light_obs, agent_obs = stale.step(1)[0], light.step(1)[0], agent.step(1)[0]
    assert np.max(np.abs(stale_obs - agent_obs)) < 1e-6
    assert np.max(np.abs(stale_obs - light_obs)) > 1.0


@pytest.mark.parametrize("seed", [0, 1, 7, 123, 2**31 + 5])
def test_reset_seed_gives_gymnasium_initial_state(seed):
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    for ours, theirs in ((Pendulum(), PendulumEnv()), (CartPole(), CartPoleEnv())):
        ours.reset(seed=seed)
        theirs.reset(seed=seed)
        np.testing.assert_array_equal(ours.state, theirs.state)
        ours.reset()   # unseeded resets continue the same Generator in both
        theirs.reset()
        np.testing.assert_array_equal(ours.state, theirs.state)


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_observation_space_bounds_equal_gymnasium(name):
    pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.pendulum import PendulumEnv
    ours = make(name).observation_space
    theirs = (PendulumEnv() if name == "Pendulum" else CartPoleEnv()).observation_space
    assert ours.shape == theirs.shape and ours.dtype == np.float64
    # Gymnasium stores float32 bounds: compare ours rounded to float32, exactly
    assert np.array_equal(ours.high.astype(np.float32), theirs.high)
    assert np.array_equal(ours.low.astype(np.float32), theirs.low)


def test_discrete_samples_equal_gymnasium_discrete_for_the_same_seed():
    gym = pytest.importorskip("gymnasium", reason=_ENV_GYM_REASON)
    ours, theirs = envs.Discrete(5), gym.spaces.Discrete(5)
    ours.seed(42)
    theirs.seed(42)
    assert [ours.sample() for _ in range(100)] == [int(theirs.sample()) for _ in range(100)]
    assert CartPole().action_space.n == gym.make("CartPole-v1").action_space.n == 2


# ----------------------------------------------------------------------------------------
# Spaces
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, n", [("Pendulum", 5), ("CartPole", 2)])
def test_action_space_samples_are_valid_and_reproducible_from_a_seed(name, n):
    env = make(name)
    env.action_space.seed(7)
    first = [env.action_space.sample() for _ in range(300)]
    env.action_space.seed(7)
    again = [env.action_space.sample() for _ in range(300)]
    env.action_space.seed(8)
    other = [env.action_space.sample() for _ in range(300)]
    assert first == again and first != other
    assert sorted(set(first)) == list(range(n)) and all(type(a) is int for a in first)
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[1] <= 1.0


def test_action_space_contains_exactly_the_actions_step_accepts():
    space = Pendulum().action_space
    assert [space.contains(a) for a in (0, 4, np.int64(2))] == [True, True, True]
    assert [space.contains(a) for a in (-1, 5, 1.0, True, "1", None)] == [False] * 6


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_observations_stay_in_observation_space(name):
    env = make(name)
    obs, _ = env.reset(seed=0)
    inside = [env.observation_space.contains(obs)]
    for t in range(400):   # Pendulum: bang-bang pumps |θ̇| to the ±8 clip
        action = (4 if obs[2] >= 0 else 0) if name == "Pendulum" else t % 2
        obs, _, terminated, truncated, _ = env.step(action)
        inside.append(env.observation_space.contains(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    assert all(inside) and len(inside) == 401
    high = env.observation_space.high
    assert not env.observation_space.contains(np.where(np.isfinite(high), high * 1.001, 0.0))
    assert not env.observation_space.contains(-np.where(np.isfinite(high), high * 1.001, 0.0))
    assert not env.observation_space.contains(np.zeros(len(high) + 1))


def test_box_bounds_are_float64_and_closed():
    box = envs.Box([0, -1], [1, 2])   # integer bounds become float64
    assert (box.low.dtype, box.high.dtype, box.dtype, box.shape) == (np.float64,) * 3 + ((2,),)
    assert box.contains(box.low) and box.contains(box.high) and box.contains([0.5, 0.0])
    assert not box.contains([0.5, 2.5]) and not box.contains([-0.1, 0.0])


def test_discrete_seed_none_and_zero_are_accepted():
    space = envs.Discrete(3)
    assert space.seed() is None and space.sample() in range(3)
    assert space.seed(0) == 0
    first = [space.sample() for _ in range(20)]
    space.seed(0)
    assert [space.sample() for _ in range(20)] == first


def test_pendulum_observation_reaches_the_speed_bound_exactly():
    env = Pendulum(length=0.3)
    env.state = (math.pi, 0.0)
    speeds = [env.step(4)[0][2] for _ in range(40)]
    assert max(speeds) == env.observation_space.high[2] == 8.0


def test_n_actions_and_obs_dim_follow_the_spaces():
    for env, n, dim in ((Pendulum(), 5, 3), (Pendulum(torques=_ENV_WIDE_TORQUES), 7, 3),
                        (CartPole(), 2, 4)):
        assert (env.n_actions, env.action_space.n, env.obs_dim) == (n, n, dim)
        assert env.observation_space.shape == (dim,) and env.observation_space.dtype == float


# ----------------------------------------------------------------------------------------
# Determinism, the masscart = 0.001 expert, shapes, truncation
# ----------------------------------------------------------------------------------------

def _env_rollout(env, seed, n_steps):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, _ = env.step(int(rng.integers(env.n_actions)))
        out.append(np.append(obs, reward))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate(out)


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_same_seed_gives_identical_trajectories(name):
    a = _env_rollout(make(name), 3, 500)
    b = _env_rollout(make(name), 3, 500)
    c = _env_rollout(make(name), 4, 500)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or np.max(np.abs(a - c)) > 0.0


def test_env_generator_is_created_by_reset_and_kept_by_unseeded_resets():
    env = CartPole()
    assert env.np_random is None
    env.reset()
    rng = env.np_random
    env.reset()
    assert env.np_random is rng
    env.reset(seed=1)
    assert env.np_random is not rng
    # the seeded reset drew the 4 start components; the Generator continues after them
    assert np.array_equal(env.np_random.random(3), np.random.default_rng(1).random(7)[4:])


def _env_longest_episode(env, state, depth):
    """Most steps any action sequence of length <= depth lasts from ``state``
    (the terminating step counted); exhaustive search."""
    if depth == 0:
        return 0
    best = 0
    for action in range(env.n_actions):
        env.state = state
        _, _, terminated, _, _ = env.step(action)
        best = max(best, 1 if terminated else 1 + _env_longest_episode(env, env.state,
                                                                       depth - 1))
    return best


def test_cartpole_masscart_0001_no_sequence_survives_past_step_2():
    zero = (0.0, 0.0, 0.0, 0.0)
    assert _env_longest_episode(CartPole(length=0.5, masscart=0.001), zero, depth=8) == 2
    # the agent's cart survives the whole search depth from the same state
    assert _env_longest_episode(CartPole(length=0.5, masscart=1.0), zero, depth=8) == 8


@pytest.mark.parametrize("name, dim", [("Pendulum", 3), ("CartPole", 4)])
def test_observations_are_fresh_float64_arrays_of_obs_dim(name, dim):
    env = make(name)
    obs, info = env.reset(seed=0)
    assert (obs.dtype, obs.shape, env.obs_dim, info) == (np.float64, (dim,), dim, {})
    obs2, reward, terminated, truncated, info = env.step(0)
    assert (obs2.dtype, obs2.shape, type(reward), type(terminated), type(truncated)) == (
        np.float64, (dim,), float, bool, bool)
    before = env.state
    obs2[:] = 99.0   # the caller owns the array: the env state must not change
    assert env.state == before
    assert len(env.state) == (2 if name == "Pendulum" else 4)


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_truncation_at_max_steps(name):
    env = make(name, max_steps=5)
    env.reset(seed=0)
    env.state = (0.0,) * len(env.state)   # CartPole: 5 steps from rest stay inside
    flags = [env.step(0)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    assert env.elapsed_steps == 5
    with pytest.raises(RuntimeError, match="truncated at step 5"):
        env.step(0)
    env.reset()
    assert env.elapsed_steps == 0 and env.step(0)[3] is False


def test_cartpole_termination_is_strict_at_both_thresholds():
    env = CartPole()
    x_max, theta_max = env.x_threshold, env.theta_threshold_radians
    assert (x_max, theta_max) == (2.4, 12 * 2 * math.pi / 360)
    flags = []
    for start in [(x_max, 0.0, 0.0, 0.0), (-x_max, 0.0, 0.0, 0.0), (0.0, 0.0, theta_max, 0.0),
                  (0.0, 0.0, -theta_max, 0.0), (x_max + 1e-12, 0.0, 0.0, 0.0),
                  (0.0, 0.0, -theta_max - 1e-12, 0.0)]:
        env.state = start   # zero velocities: the step leaves x and θ exactly in place
        flags.append(env.step(0)[2])
    assert flags == [False, False, False, False, True, True]


@pytest.mark.parametrize("name", ["Pendulum", "CartPole"])
def test_one_step_episode_is_allowed(name):
    env = make(name, max_steps=1)
    env.state = (0.0,) * len(env.STATE_NAMES)
    assert env.step(0)[3] is True and env.max_steps == 1


def test_defaults_are_the_agents_and_gymnasiums_parameters():
    assert repr(Pendulum()) == ("Pendulum(length=1.0, mass=1.0, gravity=10.0, torques=(-2.0, "
                                "-1.0, 0.0, 1.0, 2.0), max_steps=200, version='v1')")
    assert repr(CartPole()) == ("CartPole(length=0.5, masscart=1.0, masspole=0.1, "
                                "gravity=9.8, max_steps=200)")


def test_cartpole_step_after_termination_raises_until_reset():
    env = CartPole(masscart=0.001)
    env.state = (0.0, 0.0, 0.0, 0.0)
    assert [env.step(1)[2] for _ in range(2)] == [False, True]
    with pytest.raises(RuntimeError, match="terminated at step 2"):
        env.step(1)
    env.reset(seed=0)
    assert env.step(1)[3] is False


def test_step_before_reset_raises():
    for env in (Pendulum(), CartPole()):
        with pytest.raises(RuntimeError, match=r"^step\(action=0\) called before reset\(\); "):
            env.step(0)
        assert env.elapsed_steps == 0 and env.state is None


def test_numpy_integer_actions_equal_int_actions():
    a, b = Pendulum(), Pendulum()
    a.state = b.state = (1.0, 0.5)
    obs_a, r_a = a.step(np.int64(3))[:2]
    obs_b, r_b = b.step(3)[:2]
    assert np.array_equal(obs_a, obs_b) and r_a == r_b


def test_rejected_action_does_not_advance_the_episode():
    env = CartPole()
    env.reset(seed=0)
    before = env.state
    for action in (2, 1.0, True):
        with pytest.raises((TypeError, ValueError)):
            env.step(action)
    assert env.elapsed_steps == 0 and env.state == before


def test_state_assignment_accepts_arrays_as_plain_floats():
    env = CartPole()
    env.state = np.array([0.0, 1.0, 0.0, 0.0])
    assert env.state == (0.0, 1.0, 0.0, 0.0) and type(env.state[1]) is float


def test_derived_quantities_follow_parameters():
    env = CartPole(length=1.2, masscart=5.0, masspole=0.2)
    assert abs(env.total_mass - 5.2) < 1e-15 and abs(env.polemass_length - 0.24) < 1e-15
    pend = Pendulum(length=0.5, mass=2.0, gravity=10.0)
    assert abs(pend.torque_coefficient - 6.0) < 1e-15
    assert abs(pend.gravity_coefficient - 30.0) < 1e-15


def test_repr_lists_every_constructor_parameter():
    assert repr(Pendulum(length=0.5, max_steps=7, version="v0")) == (
        "Pendulum(length=0.5, mass=1.0, gravity=10.0, torques=(-2.0, -1.0, 0.0, 1.0, 2.0), "
        "max_steps=7, version='v0')")


def test_paper_experts_table_is_table_1():
    assert {k: {kk: dict(vv) for kk, vv in v.items()} for k, v in PAPER_EXPERTS.items()} == {
        "Pendulum": {"agent": {"length": 1.0, "mass": 1.0},
                     "experts": {"length": (0.3, 0.5, 1.2, 1.5, 1.7),
                                 "mass": (0.1, 0.6, 1.2, 1.8, 2.0)}},
        "CartPole": {"agent": {"length": 0.5, "masscart": 1.0},
                     "experts": {"length": (0.1, 0.3, 1.2, 1.5, 2.0),
                                 "masscart": (0.001, 0.5, 2.1, 5.0, 8.0)}},
    }
    assert expert_params("CartPole", "masscart")[0] == {"length": 0.5, "masscart": 0.001}
    assert len(_ENV_PENDULUM_PARAMS) == len(_ENV_CARTPOLE_PARAMS) == 11
    with pytest.raises(TypeError):
        PAPER_EXPERTS["Pendulum"]["agent"]["length"] = 2.0


# ----------------------------------------------------------------------------------------
# Bad input: one table (call, exception, message regex)
# ----------------------------------------------------------------------------------------

def _env_call(f, *args, **kwargs):
    """``f(*args, **kwargs)`` deferred to the test (a row of the bad-input table)."""
    return lambda: f(*args, **kwargs)


def _env_started(name):
    env = make(name)
    env.reset(seed=0)
    return env


_ENV_BAD_NUMBERS = [(0.0, ValueError), (-1.0, ValueError), (float("nan"), ValueError),
                    (float("inf"), ValueError), ("1.0", TypeError), (True, TypeError),
                    (None, TypeError)]
_ENV_PHYSICAL = [("Pendulum", "length", "rod length in m"),
                 ("Pendulum", "mass", "rod mass in kg"), ("Pendulum", "gravity", r"m/s\^2"),
                 ("CartPole", "length", "HALF pole length in m"),
                 ("CartPole", "masscart", "cart mass in kg"),
                 ("CartPole", "masspole", "pole mass in kg"), ("CartPole", "gravity", r"m/s\^2")]
_ENV_BAD_ACTIONS = [(1.0, TypeError), (True, TypeError), (np.bool_(False), TypeError),
                    (np.float64(1.0), TypeError), ("1", TypeError), (None, TypeError),
                    (-1, ValueError), (5, ValueError), (np.int64(7), ValueError)]
_ENV_BAD_STATES = [((1.0,), ValueError, "got 1 values"), ((1.0, 2.0, 3.0), ValueError, "got 3"),
                   ((float("nan"), 0.0), ValueError, "theta=nan"),
                   ((0.0, float("inf")), ValueError, "theta_dot=inf"),
                   (("a", 0.0), TypeError, "theta='a' of type str"),
                   ((True, 0.0), TypeError, "theta=True of type bool"),
                   ("ab", TypeError, "got 'ab' of type str"), (None, TypeError, "got None"),
                   (3.0, TypeError, "got 3.0 of type float"),
                   (np.array([0.0, 0.0, np.nan]), ValueError, "got 3 values")]
_ENV_BAD = (
    [pytest.param(_env_call(make, name, **{arg: value}), error,
                  rf"^{arg} must be a finite positive number \({unit}\), got {value!r}"
                  + (f" of type {type(value).__name__}" if error is TypeError else "$"),
                  id=f"{name}-{arg}={value!r}")
     for name, arg, unit in _ENV_PHYSICAL for value, error in _ENV_BAD_NUMBERS]
    + [pytest.param(_env_call(cls, max_steps=value), error,
                    rf"^max_steps must be an integer >= 1, got {value!r}"
                    + (f" of type {type(value).__name__}" if error is TypeError else "$"),
                    id=f"{cls.__name__}-max_steps={value!r}")
       for cls in (Pendulum, CartPole)
       for value, error in [(0, ValueError), (-3, ValueError), (1.5, TypeError),
                            (200.0, TypeError), (True, TypeError)]]
    + [pytest.param(_env_call(Pendulum, torques=value), error, regex, id=f"torques={value!r}")
       for value, error, regex in [((), ValueError, "non-empty .*got 0 values"),
                                   ("abc", TypeError, "torques must be"),
                                   ((1.0, "2"), TypeError, r"torques\[1\]='2'"),
                                   ((0.0, float("nan")), ValueError, r"torques\[1\]=nan"),
                                   ((True, 1.0), TypeError, r"torques\[0\]=True"),
                                   (2.0, TypeError, "torques must be .*got 2.0 of type float")]]
    + [pytest.param(_env_call(Pendulum, version=value), ValueError,
                    rf"^version must be one of .*got {value!r}", id=f"version={value!r}")
       for value in ["v2", "V1", 1, None]]
    + [pytest.param(_env_call(make, value), ValueError, rf"^name must be one of .*got {value!r}",
                    id=f"make-name={value!r}") for value in ["Acrobot", "pendulum", None]]
    + [pytest.param(_env_call(expert_params, *args), ValueError, regex, id=f"expert_params{args}")
       for args, regex in [(("Acrobot", "length"), "^name must be one of"),
                           (("Pendulum", "masscart"), "^varied must be one of"),
                           (("CartPole", None), "^varied must be one of")]]
    + [pytest.param(_env_call(_env_started(name).step, value), error,
                    rf"^action must be an integer in range\({n}\), got "
                    + (f".* of type {type(value).__name__}$" if error is TypeError else ""),
                    id=f"{name}-action={value!r}")
       for name, n in [("Pendulum", 5), ("CartPole", 2)] for value, error in _ENV_BAD_ACTIONS]
    + [pytest.param(_env_call(setattr, Pendulum(), "state", value), error,
                    rf"^Pendulum\.state must be a length-2 .*{regex}", id=f"state={value!r}")
       for value, error, regex in _ENV_BAD_STATES[:-1]]
    + [pytest.param(_env_call(setattr, CartPole(), "state", _ENV_BAD_STATES[-1][0]), ValueError,
                    r"^CartPole\.state must be a length-4 .*got 3 values", id="cartpole-state")]
    + [pytest.param(_env_call(call, seed=value), error,
                    rf"^seed must be an integer >= 0, got {value!r}"
                    + (f" of type {type(value).__name__}" if error is TypeError else "$"),
                    id=f"{what}-seed={value!r}")
       for what, call in [("reset", CartPole().reset), ("space", envs.Discrete(2).seed)]
       for value, error in [(-1, ValueError), (1.5, TypeError), (True, TypeError),
                            ("0", TypeError)]]
    + [pytest.param(_env_call(setattr, make(name), arg, 2.0), AttributeError,
                    rf"^{name}\.{arg} is read-only", id=f"{name}.{arg}=2.0")
       for name, arg in [("Pendulum", "length"), ("Pendulum", "mass"), ("Pendulum", "torques"),
                         ("Pendulum", "max_steps"), ("CartPole", "length"),
                         ("CartPole", "masscart"), ("CartPole", "gravity")]]
)


@pytest.mark.parametrize("call, error, regex", _ENV_BAD)
def test_envs_bad_input_raises_naming_the_argument(call, error, regex):
    with pytest.raises(error, match=regex):
        call()


def test_refused_parameter_assignment_keeps_the_parameter():
    env = CartPole()
    with pytest.raises(AttributeError):
        env.length = 2.0
    assert env.length == 0.5 and env.polemass_length == 0.05


# =========================================================================================
# 3. dqn_numpy.py
# =========================================================================================
def _dqn_rel_err(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(a) + np.linalg.norm(b), 1e-300)


def _dqn_fd_grad(f, params, h=1e-6):
    """Central finite differences of the scalar f() w.r.t. the array ``params`` (in place)."""
    g = np.empty_like(params)
    for i in range(params.size):
        old = params[i]
        params[i] = old + h
        fp = f()
        params[i] = old - h
        fm = f()
        params[i] = old
        g[i] = (fp - fm) / (2 * h)
    return g


def _dqn_filled_agent(config, n=300, seed=0, reward_scale=1.0):
    """An agent (d = 4, A = 3) whose replay holds n random transitions, 20% terminal."""
    agent = dq.DQNAgent(4, 3, config)
    rng = np.random.default_rng(seed)
    agent.buffer.add(rng.normal(size=(n, 4)), rng.integers(0, 3, n),
                     reward_scale * rng.normal(size=n), rng.normal(size=(n, 4)),
                     rng.random(n) < 0.2)
    return agent


def _dqn_reference_td_errors(agent, batch):
    """δ_i = Q(s_i, a_i) − y_i transition by transition, the target written out here."""
    cfg, out = agent.config, []
    for s, a, r, s2, term in zip(*(batch[k] for k in ("obs", "action", "reward", "next_obs",
                                                       "terminated"))):
        q_next = agent.target.forward(s2[None])[0]
        a_star = np.argmax(agent.online.forward(s2[None])[0] if cfg.double_dqn else q_next)
        y = r if term else r + cfg.gamma * q_next[a_star]
        out.append(agent.online.forward(s[None])[0][a] - y)
    return np.array(out)


class _dqn_CounterEnv:
    """Deterministic env: obs (t, last action), reward 10 t + a at step t (1-based); the
    episode ends after ``length`` steps, terminated or truncated."""

    obs_dim, n_actions = 2, 3

    def __init__(self, length=5, terminate=True, reset_shape=(2,), step_shape=(2,)):
        self.length, self.terminate, self.t = length, terminate, 0
        self.reset_shape, self.step_shape = reset_shape, step_shape

    def reset(self, seed=None):
        self.t = 0
        return np.array([0.0, -1.0], np.float32).reshape(self.reset_shape), {}

    def step(self, action):
        self.t += 1
        end = self.t >= self.length
        obs = np.array([self.t, action], np.float32).reshape(self.step_shape)   # as Gymnasium
        return obs, 10.0 * self.t + action, end and self.terminate, end and not self.terminate, {}


def _dqn_counter_run(length=5, terminate=True, episodes=4, reward_fn=None, **cfg):
    cfg = dq.DQNConfig(**{"seed": 0, "learning_starts": 10**6, "eval_every": 0, **cfg})
    return dq.train(_dqn_CounterEnv(length, terminate), cfg, episodes, reward_fn=reward_fn)


@pytest.mark.parametrize("sizes,batch", [((3, 5, 2), 4), ((4, 64, 64, 2), 32),
                                         ((2, 7, 3, 5, 1), 6), ((6, 1), 3)])
def test_mlp_gradient_matches_finite_differences(sizes, batch):
    rng = np.random.default_rng(1)
    net = dq.MLP(sizes, rng)
    x = rng.normal(size=(batch, sizes[0]))
    w = rng.normal(size=(batch, sizes[-1]))          # L = Σ w ⊙ y, so dL/dy = w
    net.forward(x)
    g = net.backward(w).copy()
    fd = _dqn_fd_grad(lambda: float(np.sum(w * net.forward(x))), net.params)
    assert _dqn_rel_err(g, fd) < 1e-6


def test_mlp_forward_is_relu_of_affine_layers_with_linear_output():
    net = dq.MLP((3, 4, 2), np.random.default_rng(0))
    x = np.random.default_rng(1).normal(size=(5, 3))
    h = np.maximum(x @ net.W[0] + net.b[0], 0.0)                  # W[l] is W_lᵀ (n_{l−1}, n_l)
    np.testing.assert_allclose(net.forward(x), h @ net.W[1] + net.b[1], rtol=1e-14)
    bound = 1 / np.sqrt(3)
    assert np.abs(net.W[0]).max() <= bound and np.abs(net.W[0]).max() > 0.7 * bound
    b = dq.MLP((4, 200), np.random.default_rng(0)).b[0]     # biases U(−1/2, 1/2) as W
    assert -0.5 <= b.min() < -0.45 and 0.45 < b.max() <= 0.5


@pytest.mark.parametrize("loss,kappa", [("huber", 1.0), ("huber", 2.5), ("mse", 1.0)])
def test_td_loss_gradient_matches_finite_differences(loss, kappa):
    cfg = dq.DQNConfig(hidden=(16, 16), batch_size=32, loss=loss, huber_delta=kappa,
                       dtype="float64")
    agent = _dqn_filled_agent(cfg, reward_scale=6.0)     # |δ| on both sides of κ
    agent.target.params[:] += 0.1 * np.random.default_rng(2).normal(size=agent.target.params.size)
    batch = agent.buffer.sample(32)
    delta = _dqn_reference_td_errors(agent, batch)
    assert 3 <= np.sum(np.abs(delta) > kappa) <= 29
    _, g = agent.loss_and_grad(batch)
    g = g.copy()
    fd = _dqn_fd_grad(lambda: agent.loss_and_grad(batch)[0], agent.online.params)
    assert _dqn_rel_err(g, fd) < 1e-6


@pytest.mark.parametrize("loss,kappa,double", [("huber", 1.0, True), ("huber", 2.5, True),
                                               ("huber", 1.0, False), ("mse", 1.0, True)])
def test_td_loss_is_mean_huber_of_the_bellman_td_error(loss, kappa, double):
    cfg = dq.DQNConfig(hidden=(8,), batch_size=64, loss=loss, huber_delta=kappa,
                       double_dqn=double, gamma=0.9, dtype="float64")
    agent = _dqn_filled_agent(cfg, reward_scale=6.0)
    agent.target.params[:] = np.random.default_rng(4).normal(size=agent.target.params.size)
    batch = agent.buffer.sample(64)
    s2 = batch["next_obs"]
    # the online and the target networks disagree on a* for some s': double DQN matters
    assert np.sum(agent.online.forward(s2).argmax(1) != agent.target.forward(s2).argmax(1)) > 5
    assert 5 < batch["terminated"].sum() < 59
    d = _dqn_reference_td_errors(agent, batch)
    if loss == "huber":
        assert 5 < np.sum(np.abs(d) > kappa) < 59
        rho = np.where(np.abs(d) <= kappa, 0.5 * d**2, kappa * (np.abs(d) - 0.5 * kappa))
    else:
        rho = 0.5 * d**2
    loss_value, _ = agent.loss_and_grad(batch)
    assert loss_value == pytest.approx(rho.mean(), rel=1e-12)


def test_adam_two_steps_match_hand_arithmetic():
    p0 = np.array([1.0, -2.0, 0.5])
    g1, g2 = np.array([0.3, -4.0, 1e-9]), np.array([-1.0, 2.0, 0.5])
    p = p0.copy()
    opt = dq.Adam(p, lr=0.01, beta1=0.8, beta2=0.99, eps=1e-3)
    opt.step(g1)
    m1, v1 = 0.2 * g1, 0.01 * g1**2
    p1 = p0 - 0.01 * (m1 / 0.2) / (np.sqrt(v1 / 0.01) + 1e-3)
    np.testing.assert_allclose(p, p1, rtol=1e-13)
    opt.step(g2)
    m2, v2 = 0.8 * m1 + 0.2 * g2, 0.99 * v1 + 0.01 * g2**2
    p2 = p1 - 0.01 * (m2 / (1 - 0.8**2)) / (np.sqrt(v2 / (1 - 0.99**2)) + 1e-3)
    np.testing.assert_allclose(p, p2, rtol=1e-13)
    np.testing.assert_allclose(opt.m, m2, rtol=1e-14)
    np.testing.assert_allclose(opt.v, v2, rtol=1e-14)


def test_adam_defaults_are_kingma_and_ba():
    p, g = np.array([1.0, 2.0]), np.array([3.0, -1e-8])
    dq.Adam(p).step(g)                                 # first step: m̂ = g, v̂ = g²
    np.testing.assert_allclose(p, [1.0, 2.0] - 1e-3 * g / (np.abs(g) + 1e-8), rtol=1e-15)


def test_adam_minimises_an_ill_conditioned_quadratic():
    c = np.array([3.0, -1.0, 0.5, 10.0])
    scale = np.array([1.0, 10.0, 0.1, 100.0])
    p = np.zeros(4)
    opt = dq.Adam(p, lr=0.05)
    for _ in range(3000):
        opt.step(scale * (p - c))                      # ∇ ½ Σ scale (p − c)²
    assert np.max(np.abs(p - c)) < 1e-3


def test_subnormal_flush_zeroes_only_tiny_moments_every_flush_every_steps():
    p = np.zeros(4)
    opt = dq.Adam(p, lr=1e-3, beta1=0.5, beta2=0.5, flush_every=2)   # threshold 1e-30
    opt.m[:] = [5e-320, -1e-31, 1e-20, 4e-30]
    opt.v[:] = [5e-320, 1e-31, 1e-20, 4e-30]
    opt.step(np.zeros(4))
    assert opt.m[0] > 0 and opt.m[1] < 0                # step 1: no flush yet
    opt.step(np.zeros(4))
    assert opt.m.tolist() == [0.0, 0.0, 0.25e-20, 1e-30] == opt.v.tolist()   # 1e-30 stays


def test_unflushed_moment_of_a_dead_unit_sticks_in_the_subnormals():
    p = np.zeros(1)
    opt = dq.Adam(p, lr=1e-3)                          # default: no flush
    opt.step(np.ones(1))
    for _ in range(8000):                              # gradient exactly 0 afterwards
        opt.step(np.zeros(1))
    stuck = opt.m[0]
    assert 0.0 < stuck < np.finfo(float).tiny          # subnormal, not 0
    for _ in range(1000):
        opt.step(np.zeros(1))
    assert opt.m[0] == stuck                           # β1 · m rounds back to m: it never leaves


def test_replay_wraps_around_and_keeps_the_newest():
    buf = dq.ReplayBuffer(5, 2, np.random.default_rng(0))
    for start in (0, 3, 6):                            # 9 transitions into 5 slots
        r = np.arange(start, start + 3, dtype=float)
        buf.add(np.c_[r, r], np.ones(3, int), r, np.c_[r, -r], r > 6)
    assert buf.size == 5 and buf.pos == 4
    stored = buf.stored()
    assert stored["reward"].tolist() == [5.0, 6.0, 7.0, 8.0, 4.0]   # slot 3 got transition 8
    np.testing.assert_array_equal(stored["next_obs"][:, 1], -stored["reward"])
    np.testing.assert_array_equal(stored["obs"][:, 0], stored["reward"])
    assert stored["terminated"].tolist() == [False, False, True, True, False]
    assert stored["action"].tolist() == [1] * 5


def test_replay_add_of_more_than_capacity_keeps_the_last_capacity():
    buf = dq.ReplayBuffer(3, 1, np.random.default_rng(0))
    buf.add(np.zeros((1, 1)), [0], [-1.0], np.zeros((1, 1)), [False])
    r = np.arange(7.0)
    buf.add(r[:, None], np.zeros(7, int), r, r[:, None], np.zeros(7, bool))
    assert buf.size == 3 and buf.pos == 2
    assert buf.stored()["reward"].tolist() == [5.0, 6.0, 4.0]        # pos = 2 holds the oldest


def test_replay_samples_only_filled_slots_uniformly():
    buf = dq.ReplayBuffer(100, 1, np.random.default_rng(0))
    r = np.arange(7, dtype=float) + 1.0
    buf.add(r[:, None], np.ones(7, int), r, r[:, None], np.zeros(7, bool))
    batch = buf.sample(7000)
    counts = np.bincount(batch["reward"].astype(int), minlength=8)
    assert counts[0] == 0                              # never an empty (zero) slot
    assert counts[1:].min() > 850 and counts[1:].max() < 1150   # 1000 ± 4.8σ
    assert np.all(batch["action"] == 1)
    np.testing.assert_array_equal(batch["obs"][:, 0], batch["reward"])


def test_termination_stops_the_bootstrap_and_truncation_does_not():
    cfg = dq.DQNConfig(hidden=(8,), gamma=0.5, loss="mse", double_dqn=False, dtype="float64")
    agent = dq.DQNAgent(2, 2, cfg)
    s2 = np.array([[1.0, -2.0], [1.0, -2.0]])
    batch = {"obs": np.zeros((2, 2)), "action": np.array([0, 0]), "reward": np.array([1.0, 1.0]),
             "next_obs": s2, "terminated": np.array([True, False])}   # terminal, truncated
    q0 = agent.online.forward(np.zeros((1, 2)))[0, 0]
    bootstrap = 0.5 * agent.target.forward(s2[:1])[0].max()          # γ max_a Q⁻(s', a)
    assert abs(bootstrap) > 1e-2
    expected = 0.5 * ((q0 - 1.0) ** 2 + (q0 - 1.0 - bootstrap) ** 2) / 2
    assert agent.loss_and_grad(batch)[0] == pytest.approx(expected, rel=1e-12)


def test_train_stores_termination_only_at_a_terminal_end():
    _, agent = _dqn_counter_run(length=5, terminate=True, episodes=3)
    assert agent.buffer.stored()["terminated"].tolist() == [False] * 4 + [True] + \
        [False] * 4 + [True] + [False] * 4 + [True]
    _, agent = _dqn_counter_run(length=5, terminate=False, episodes=3)   # env truncates
    assert agent.buffer.size == 15 and not agent.buffer.stored()["terminated"].any()
    hist, agent = _dqn_counter_run(length=50, terminate=True, episodes=2, max_steps=7)
    assert hist["length"].tolist() == [7, 7] and not agent.buffer.stored()["terminated"].any()


def test_train_advances_the_observation_and_stores_transitions_in_time_order():
    hist, agent = _dqn_counter_run(length=4, episodes=3, reward_scale=0.5)
    st = agent.buffer.stored()
    t = np.tile(np.arange(4.0), 3)
    np.testing.assert_array_equal(st["obs"][:, 0], t)                 # s_t has time t
    np.testing.assert_array_equal(st["obs"][::4, 1], [-1.0] * 3)      # s_0 from reset
    np.testing.assert_array_equal(st["next_obs"][:, 0], t + 1)        # s_{t+1}
    np.testing.assert_array_equal(st["next_obs"][:, 1], st["action"])  # a_t led to s_{t+1}
    np.testing.assert_array_equal(st["obs"][1:4, 1], st["action"][:3])
    np.testing.assert_array_equal(st["reward"], 0.5 * (10.0 * (t + 1) + st["action"]))
    np.testing.assert_array_equal(hist["return"], [100.0 + st["action"][4 * e:4 * e + 4].sum()
                                                   for e in range(3)])  # unscaled


def test_reward_fn_rewards_are_what_reach_replay_in_time_order():
    seen = []

    def reward_fn(next_obs):
        seen.append(next_obs.copy())
        return 0.25 + next_obs[:, 0] ** 2              # increasing in time: order is visible

    hist, agent = _dqn_counter_run(length=6, episodes=3, reward_fn=reward_fn, reward_scale=2.0)
    st = agent.buffer.stored()
    assert [len(s) for s in seen] == [6, 6, 6]
    np.testing.assert_array_equal(np.concatenate(seen), st["next_obs"])
    np.testing.assert_array_equal(st["reward"], 2.0 * (0.25 + st["next_obs"][:, 0] ** 2))
    np.testing.assert_array_equal(hist["imitation_return"], [0.25 * 6 + 91.0] * 3)
    assert np.all(hist["return"] >= 210.0)             # the true return, never reward_fn's


def test_imitation_score_not_true_return_selects_the_best_checkpoint():
    hist, _ = _dqn_counter_run(length=5, episodes=4, eval_every=2, eval_episodes=2,
                               reward_fn=lambda s: np.full(len(s), 3.0))
    assert hist["eval_score"].tolist() == [15.0, 15.0]
    assert np.all(hist["eval_return"] >= 150.0)
    assert hist["best_episode"] == 4                   # ties: the later checkpoint


def test_updates_start_after_learning_starts_and_follow_train_every():
    _, agent = _dqn_counter_run(length=9, episodes=6, learning_starts=20, batch_size=8,
                                train_every=4)
    # replay holds 9 e transitions during episode e; updates at global steps 28..54 ≡ 0 mod 4
    assert agent.n_updates == len([s for s in range(28, 55) if s % 4 == 0]) == 7
    assert np.isfinite(agent.online.params).all()      # keep_best without evaluations: kept
    _, agent = _dqn_counter_run(length=10, episodes=3, learning_starts=0, batch_size=12)
    assert agent.n_updates == 10                       # batch_size still gates: from episode 3


def test_target_network_syncs_every_target_update_every_updates():
    agent = _dqn_filled_agent(dq.DQNConfig(target_update_every=3))
    start = agent.target.params.copy()
    synced = []
    for _ in range(7):
        agent.update()
        synced.append(np.array_equal(agent.target.params, agent.online.params))
    assert synced == [False, False, True, False, False, True, False]
    assert not np.array_equal(agent.target.params, start)


def test_epsilon_decays_linearly_then_holds_eps_end():
    cfg = dq.DQNConfig(eps_start=0.9, eps_end=0.3, eps_decay_episodes=4)
    assert [dq.epsilon_at(e, cfg) for e in range(7)] == pytest.approx(
        [0.9, 0.75, 0.6, 0.45, 0.3, 0.3, 0.3], abs=1e-15)
    assert dq.epsilon_at(4, cfg) == 0.3 and dq.epsilon_at(1000, cfg) == 0.3
    hist, _ = _dqn_counter_run(episodes=6, eps_start=0.9, eps_end=0.3, eps_decay_episodes=4)
    assert hist["epsilon"].tolist() == [dq.epsilon_at(e, cfg) for e in range(6)]
    assert dq.epsilon_at(3, dq.DQNConfig(eps_decay_episodes=0)) == 0.01


def test_act_explores_with_probability_epsilon():
    agent = dq.DQNAgent(4, 3, dq.DQNConfig(seed=1))
    obs = np.array([0.1, -0.2, 0.3, 0.0])
    greedy = agent.greedy_action(obs)
    acts = np.array([agent.act(obs, 0.6) for _ in range(6000)])
    # a non-greedy action has probability 0.6 · 2/3 = 0.4
    assert abs(np.mean(acts != greedy) - 0.4) < 0.03
    assert set(acts.tolist()) == {0, 1, 2}
    assert all(agent.act(obs, 0.0) == greedy for _ in range(100))


def test_rollout_returns_next_states_and_the_return_and_honours_max_steps():
    states, total = dq.rollout(_dqn_CounterEnv(length=5), lambda obs: 2, seed=0)
    np.testing.assert_array_equal(states, [[t, 2.0] for t in range(1, 6)])
    assert states.dtype == np.float64                  # from the env's float32
    assert total == 10.0 * 15 + 2 * 5
    states, total = dq.rollout(_dqn_CounterEnv(length=50), lambda obs: 0, seed=0, max_steps=3)
    assert len(states) == 3 and total == 60.0
    returns = dq.evaluate(dq.DQNAgent(2, 3, dq.DQNConfig(max_steps=4)), _dqn_CounterEnv(50), 3, 0)
    assert returns.shape == (3,) and np.all((returns >= 100.0) & (returns <= 108.0))


def test_rollout_and_evaluate_start_from_the_seeded_reset():
    env = envs.Pendulum()
    env.reset(seed=5)
    first = env.step(4)[0]
    states, _ = dq.rollout(envs.Pendulum(), lambda obs: 4, seed=5, max_steps=3)
    np.testing.assert_array_equal(states[0], first)
    agent = dq.DQNAgent(3, 5, dq.DQNConfig(max_steps=20))
    r7 = dq.evaluate(agent, envs.Pendulum(), 3, seed=7)
    assert r7.tolist() == dq.evaluate(agent, envs.Pendulum(), 3, seed=7).tolist()
    assert len(set(r7.tolist())) == 3 and not np.array_equal(r7, dq.evaluate(agent, env, 3, 8))


def test_evaluations_use_eval_env_its_fixed_start_states_and_max_steps():
    cfg = dq.DQNConfig(learning_starts=10**6, eval_every=1, eval_episodes=2, max_steps=7)
    hist, _ = dq.train(_dqn_CounterEnv(length=4), cfg, 3, eval_env=_dqn_CounterEnv(length=50))
    assert np.all((hist["eval_return"] >= 280) & (hist["eval_return"] <= 294))   # 7 steps
    cfg = dq.DQNConfig(learning_starts=10**6, eval_every=1, eval_episodes=2, max_steps=30)
    hist, _ = dq.train(envs.Pendulum(), cfg, 3)
    assert len(set(hist["eval_return"].tolist())) == 1  # same weights, same start states


def test_train_defaults_to_dqnconfig_and_300_episodes():
    hist, agent = dq.train(_dqn_CounterEnv(length=1))
    assert hist["return"].shape == (300,) and agent.config == dq.DQNConfig()


def test_boundary_configs_are_accepted():
    assert dq.DQNConfig(eps_start=0.5, eps_end=0.5).eps_end == 0.5
    assert dq.DQNConfig(buffer_size=32, batch_size=32).batch_size == 32
    assert dq.DQNAgent(4, 1).greedy_action(np.zeros(4)) == 0


def test_agent_flushes_adam_moments_every_flush_every_updates():
    agent = _dqn_filled_agent(dq.DQNConfig(flush_every=2, flush_threshold=1.0))
    agent.update()
    assert np.count_nonzero(agent.optim.m) > 1000
    agent.update()
    assert not agent.optim.m.any() and not agent.optim.v.any()


def test_keep_best_returns_the_weights_of_the_best_evaluation():
    import dataclasses
    cfg = dq.DQNConfig(seed=4, learning_starts=100, eval_every=3, eval_episodes=3)
    hist, agent = dq.train(envs.CartPole(), cfg, episodes=15)
    scores = hist["eval_score"]
    best = hist["eval_episode"][len(scores) - 1 - np.argmax(scores[::-1])]   # last of the max
    assert hist["best_episode"] == best < 15 and len(set(scores.tolist())) > 1
    np.testing.assert_array_equal(hist["eval_score"], hist["eval_return"])
    _, at_best = dq.train(envs.CartPole(), dataclasses.replace(cfg, keep_best=False), int(best))
    np.testing.assert_array_equal(agent.online.params, at_best.online.params)
    np.testing.assert_array_equal(agent.target.params, agent.online.params)
    h_last, last = dq.train(envs.CartPole(), dataclasses.replace(cfg, keep_best=False), 15)
    assert h_last["best_episode"] == 15
    assert not np.array_equal(last.online.params, at_best.online.params)


def test_short_cartpole_run_improves_return():
    hist, agent = dq.train(envs.CartPole(), dq.DQNConfig(seed=0), episodes=100)
    assert hist["return"][:10].mean() < 40
    assert dq.evaluate(agent, envs.CartPole(), 10, seed=123).mean() >= 120


def test_same_seed_gives_bitwise_identical_training():
    cfg = dq.DQNConfig(seed=3, learning_starts=100, eval_every=5)
    h1, a1 = dq.train(envs.CartPole(), cfg, episodes=25)
    h2, a2 = dq.train(envs.CartPole(), cfg, episodes=25)
    for key in h1:
        assert np.array_equal(h1[key], h2[key], equal_nan=True), key
    assert np.array_equal(a1.online.params, a2.online.params)
    assert not np.isnan(h1["loss"][-1])
    h3, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=4, learning_starts=100, eval_every=5),
                     episodes=25)
    assert not np.array_equal(h1["return"], h3["return"])


def test_save_load_gives_the_same_agent(tmp_path):
    agent = _dqn_filled_agent(dq.DQNConfig(seed=5, hidden=(16, 8), target_update_every=7))
    for _ in range(20):
        agent.update()
    agent.save(tmp_path / "agent.npz")
    loaded = dq.DQNAgent.load(tmp_path / "agent.npz")
    obs = np.random.default_rng(0).normal(size=(200, 4)) * 2
    a1 = [agent.greedy_action(o) for o in obs]
    assert a1 == [loaded.greedy_action(o) for o in obs] and len(set(a1)) > 1
    assert np.array_equal(agent.online.params, loaded.online.params)
    assert np.array_equal(agent.target.params, loaded.target.params)
    assert not np.array_equal(agent.target.params, agent.online.params)
    assert loaded.config == agent.config and loaded.buffer.size == 0


@pytest.mark.filterwarnings("error")                   # no mean of an empty list of losses
def test_history_has_the_contract_keys_and_lengths():
    hist, _ = dq.train(envs.CartPole(), dq.DQNConfig(seed=1, eval_every=3), episodes=5)
    for key in ("return", "imitation_return", "length", "loss", "epsilon"):
        assert hist[key].shape == (5,), key
    assert sorted(hist) == sorted(["return", "imitation_return", "length", "loss", "epsilon",
                                   "eval_episode", "eval_return", "eval_score", "best_episode"])
    assert np.isnan(hist["imitation_return"]).all() and np.isnan(hist["loss"]).all()
    assert hist["eval_episode"].tolist() == [3, 5]
    assert hist["length"].dtype == hist["eval_episode"].dtype == np.int64
    assert hist["epsilon"][0] == 1.0 and np.all(np.diff(hist["epsilon"]) < 0)


class _dqn_BoxOnly:
    """A Gymnasium-like env with a 1-D observation space and no discrete action space."""

    observation_space = type("Box", (), {"shape": (6,)})()


class _dqn_Spaces(_dqn_BoxOnly):
    action_space = type("Discrete", (), {"n": 5})()
    obs_dim = 6                                        # alone, not our envs' pair of attributes


def test_env_dims_reads_our_envs_and_gymnasium_spaces():
    assert dq.env_dims(envs.Pendulum()) == (3, 5) and dq.env_dims(_dqn_Spaces()) == (6, 5)


def test_gymnasium_env_trains_through_the_same_code_path():
    gym = pytest.importorskip("gymnasium", reason="Gymnasium is the test oracle env")
    env = gym.make("CartPole-v1", max_episode_steps=200)
    assert not hasattr(env, "obs_dim")                 # read from the spaces
    hist, agent = dq.train(env, dq.DQNConfig(seed=0, learning_starts=50), episodes=10)
    assert agent.obs_dim == 4 and agent.n_actions == 2
    assert hist["length"].sum() == agent.buffer.size
    assert np.isfinite(hist["loss"][-1])


def test_float32_agent_computes_the_float64_loss_and_gradient_to_float32_precision():
    agents = {t: _dqn_filled_agent(dq.DQNConfig(dtype=t, hidden=(16,))) for t in ("float32", "float64")}
    for agent in agents.values():
        agent.target.params[:] = 0.05                  # Q⁻ ≠ Q
    batch = agents["float64"].buffer.sample(32)
    (l32, g32), (l64, g64) = (agents[t].loss_and_grad(batch) for t in ("float32", "float64"))
    assert agents["float32"].online.params.dtype == np.float32 == g32.dtype
    a32 = agents["float32"]
    assert a32.buffer.obs.dtype == a32.buffer.reward.dtype == a32.optim.m.dtype == np.float32
    assert a32.target.params.dtype == np.float32 and a32.buffer.terminated.dtype == bool
    assert agents["float32"].q_values(np.zeros(4)).dtype == np.float32
    assert abs(l32 - l64) < 1e-5 * abs(l64) and _dqn_rel_err(g32, g64) < 1e-5
    np.testing.assert_array_equal(agents["float32"].online.params,
                                  agents["float64"].online.params.astype(np.float32))


def test_diverged_weights_raise_floating_point_error():
    agent = dq.DQNAgent(4, 2)
    agent.online.params[:] = np.inf
    with pytest.raises(FloatingPointError, match="^Q-values are not finite"), \
            np.errstate(invalid="ignore"):  # inf − inf in the matmul is the point here
        agent.greedy_action(np.ones(4))


_DQN_CFG = dq.DQNConfig
_DQN_BAD_INPUTS = [
    (lambda: _DQN_CFG(eps_start=0.0, eps_end=1.0), ValueError,
     r"eps_end must be <= eps_start=0\.0, got 1\.0"),
    (lambda: _DQN_CFG(lr=0.0), ValueError, r"lr must be a real number in \(0, inf\), got 0\.0"),
    (lambda: _DQN_CFG(lr=-1e-3), ValueError, r"lr must be .*got -0\.001"),
    (lambda: _DQN_CFG(lr=float("inf")), ValueError, r"lr must be .*got inf"),
    (lambda: _DQN_CFG(huber_delta=float("nan")), ValueError, r"huber_delta must be .*got nan"),
    (lambda: _DQN_CFG(lr="0.1"), TypeError, r"lr must be a real number .*got '0\.1'"),
    (lambda: _DQN_CFG(reward_scale=True), TypeError, r"reward_scale must be a real .*got True"),
    (lambda: _DQN_CFG(gamma=1.5), ValueError, r"gamma must be a real number in \[0, 1\], got 1\.5"),
    (lambda: _DQN_CFG(eps_end=-0.5), ValueError, r"eps_end must be .*\[0, 1\], got -0\.5"),
    (lambda: _DQN_CFG(adam_beta2=1.0), ValueError, r"adam_beta2 must be .*\[0, 1\), got 1\.0"),
    (lambda: _DQN_CFG(flush_threshold=0.0), ValueError, r"flush_threshold must be .*\(0, inf\)"),
    (lambda: _DQN_CFG(buffer_size=0), ValueError, r"buffer_size must be an int >= 1, got 0"),
    (lambda: _DQN_CFG(max_steps=0), ValueError, r"max_steps must be an int >= 1, got 0"),
    (lambda: _DQN_CFG(target_update_every=0), ValueError, r"target_update_every must be .*>= 1"),
    (lambda: _DQN_CFG(seed=-1), ValueError, r"seed must be an int >= 0, got -1"),
    (lambda: _DQN_CFG(eval_every=-1), ValueError, r"eval_every must be an int >= 0, got -1"),
    (lambda: _DQN_CFG(batch_size=32.0), TypeError, r"batch_size must be an int >= 1, got 32\.0"),
    (lambda: _DQN_CFG(seed=True), TypeError, r"seed must be an int >= 0, got True"),
    (lambda: _DQN_CFG(hidden=(64, 0)), ValueError, r"hidden widths must be an int >= 1, got 0"),
    (lambda: _DQN_CFG(hidden=[64]), TypeError, r"hidden must be a non-empty tuple .*\[64\]"),
    (lambda: _DQN_CFG(hidden=()), TypeError, r"hidden must be a non-empty tuple"),
    (lambda: _DQN_CFG(loss="l1"), ValueError, r"loss must be one of \('huber', 'mse'\), got 'l1'"),
    (lambda: _DQN_CFG(dtype="float16"), ValueError, r"dtype must be one of \('float32', 'float64'\)"),
    (lambda: _DQN_CFG(double_dqn=1), TypeError, r"double_dqn must be a bool, got 1"),
    (lambda: _DQN_CFG(keep_best="yes"), TypeError, r"keep_best must be a bool, got 'yes'"),
    (lambda: _DQN_CFG(buffer_size=100, batch_size=200), ValueError,
     r"batch_size must be <= buffer_size=100, got 200"),
    (lambda: dq.DQNAgent(0, 2), ValueError, r"obs_dim must be an int >= 1, got 0"),
    (lambda: dq.DQNAgent(4, 2, config={}), TypeError, r"config must be a DQNConfig, got dict"),
    (lambda: dq.DQNAgent(4, 2).greedy_action(np.zeros(3)), ValueError,
     r"obs must be finite of shape \(4,\), got array\(\[0\., 0\., 0\.\]\)"),
    (lambda: dq.DQNAgent(4, 2).greedy_action([0.0, np.nan, 0.0, 0.0]), ValueError,
     r"obs must be finite of shape \(4,\), got \[0\.0, nan"),
    (lambda: dq.ReplayBuffer(3, 1, np.random.default_rng(0)).sample(2), ValueError,
     r"cannot sample from an empty ReplayBuffer \(size=0\)"),
    (lambda: dq.rollout(_dqn_CounterEnv(), lambda obs: 0, 0, max_steps=0), ValueError,
     r"max_steps must be an int >= 1, got 0"),
    (lambda: dq.evaluate(dq.DQNAgent(2, 3), _dqn_CounterEnv(), 0, 0), ValueError,
     r"episodes must be an int >= 1, got 0"),
    (lambda: dq.env_dims(object()), TypeError, r"env must have obs_dim/n_actions or Gymnasium"),
    (lambda: dq.train(_dqn_CounterEnv(), episodes=0), ValueError,
     r"episodes must be an int >= 1, got 0"),
    (lambda: dq.train(_dqn_CounterEnv(), config="fast"), TypeError,
     r"config must be a DQNConfig, got str"),
    (lambda: _dqn_counter_run(reward_fn=3), TypeError, r"reward_fn must be callable or None"),
    (lambda: _dqn_counter_run(reward_fn=lambda s: np.zeros(len(s), complex)), TypeError,
     r"reward_fn must return real \(int or float\) rewards, got dtype complex128"),
    (lambda: _dqn_counter_run(reward_fn=lambda s: s[:, 0] > 2), TypeError,
     r"reward_fn must return real .*got dtype bool"),
    (lambda: _dqn_counter_run(reward_fn=lambda s: np.zeros(len(s) - 1)), ValueError,
     r"reward_fn must return 5 finite rewards \(shape \(5,\)\), got array\(\[0\., 0\., 0\., 0\.\]\)"),
    (lambda: _dqn_counter_run(reward_fn=lambda s: np.full(len(s), np.nan)), ValueError,
     r"reward_fn must return 5 finite rewards .*nan"),
    (lambda: dq.train(_dqn_CounterEnv(reset_shape=(1, 2)), _DQN_CFG(eval_every=0), 1), ValueError,
     r"env observation must be finite of shape \(2,\), got array\(\[\[ 0\., -1\.\]\]"),
    (lambda: dq.train(_dqn_CounterEnv(step_shape=(2, 1)), _DQN_CFG(eval_every=0), 1), ValueError,
     r"env observation must be finite of shape \(2,\), got array\(\[\[1\.\]"),
    (lambda: _DQN_CFG(train_every=0), ValueError, r"train_every must be an int >= 1, got 0"),
    (lambda: _DQN_CFG(eval_episodes=0), ValueError, r"eval_episodes must be an int >= 1, got 0"),
    (lambda: _DQN_CFG(adam_beta1=1.0), ValueError, r"adam_beta1 must be .*\[0, 1\), got 1\.0"),
    (lambda: dq.DQNAgent(4, 0), ValueError, r"n_actions must be an int >= 1, got 0"),
    (lambda: dq.evaluate(dq.DQNAgent(2, 3), _dqn_CounterEnv(), 1, -1), ValueError,
     r"seed must be an int >= 0, got -1"),
    (lambda: dq.env_dims(_dqn_BoxOnly()), TypeError, r"env must have obs_dim/n_actions or Gymn"),
]


@pytest.mark.parametrize("call,exc,message", _DQN_BAD_INPUTS)
def test_dqn_bad_input_raises_naming_the_argument(call, exc, message):
    with pytest.raises(exc, match="^" + message):     # the message starts with the argument
        call()


# =========================================================================================
# 4. reproduce.py: the experiment, its sweep, and what users do to it
# =========================================================================================
_RP_REPO = Path(__file__).resolve().parent


def _rp_random_expert_set(setting, steps=40, seed=0):
    """Short random-policy demonstrations of the five experts: fast stand-ins for tests."""
    rng = np.random.default_rng(seed)
    env_name, _ = rp.SETTINGS[setting]
    states, meta = [], []
    for params in rp.expert_params(setting):
        env = envs.make(env_name, max_steps=steps, **params)
        states.append(dq.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                                 int(rng.integers(1000)))[0])
        meta.append({"params": params})
    return rp.ExpertSet(setting, tuple(states), tuple(meta))


class _RpCountingExecutor(concurrent.futures.ThreadPoolExecutor):
    """Any Executor works; this one also records which runs it is asked to compute."""

    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        self.submitted.append(tuple(args[1][:3]))  # (fn, args) of one task: its key
        return super().submit(fn, *args, **kwargs)


_RP_TINY = rp.ExperimentConfig(episodes=3, final_window=2, moving_window=2,
                               bootstrap_samples=200)


def _rp_quiet(line):
    pass


def _rp_run(tmp_path, executor, expert_sets, methods=("scotil", "smmotil", "random"),
            config=_RP_TINY, progress=_rp_quiet):
    return rp.run_experiment(["pendulum-length"], list(methods), seeds=2, executor=executor,
                             results_dir=tmp_path, config=config, expert_sets=expert_sets,
                             progress=progress)


def _rp_files(folder, pattern="*__seed*.npz"):
    return sorted(p.name for p in Path(folder).glob(pattern))


def test_tiny_experiment_writes_every_run_summary_and_figures(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        summary = _rp_run(tmp_path, ex, sets)
    assert len(ex.submitted) == 6
    names = _rp_files(tmp_path)
    assert [n.rsplit("__", 1)[0] for n in names] == sorted(
        [f"pendulum-length__{m}__seed{s:03d}" for m in ("scotil", "smmotil") for s in (0, 1)]
        + [f"Pendulum__random__seed{s:03d}" for s in (0, 1)])
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["settings"]["pendulum-length"]["methods"].keys() == {"scotil", "smmotil", "random"}
    assert (tmp_path / "figure3.png").stat().st_size > 1000
    assert (tmp_path / "figure3_pendulum-length.png").stat().st_size > 1000
    assert not list(tmp_path.glob("*.tmp"))
    curve = summary["settings"]["pendulum-length"]["methods"]["smmotil"]["curve_mean"]
    assert len(curve) == _RP_TINY.episodes and np.all(np.isfinite(curve))
    entry = summary["settings"]["pendulum-length"]
    for key in ("smmotil_minus_scotil", "smmotil_minus_scotil_whole_run"):
        assert entry[key]["ci_low"] <= entry[key]["difference"] <= entry[key]["ci_high"]
    saved = [np.load(p)["return"] for p in sorted(tmp_path.glob("pendulum-length__scotil__*.npz"))]
    assert np.isclose(entry["methods"]["scotil"]["whole_run_mean"],
                      np.mean([np.mean(r) for r in saved]), rtol=1e-12)


def test_resume_recomputes_only_missing_or_damaged_runs_and_says_why(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        first = _rp_run(tmp_path, ex, sets)
    with _RpCountingExecutor() as ex:
        again = _rp_run(tmp_path, ex, sets)
    assert ex.submitted == []
    assert again["settings"] == first["settings"]
    smmotil_1 = next(tmp_path.glob("pendulum-length__smmotil__seed001__*.npz"))
    scotil_0 = next(tmp_path.glob("pendulum-length__scotil__seed000__*.npz"))
    smmotil_1.unlink()
    scotil_0.write_bytes(b"not an npz file")
    lines = []
    with _RpCountingExecutor() as ex:
        resumed = _rp_run(tmp_path, ex, sets, progress=lines.append)
    assert sorted(ex.submitted) == [("pendulum-length", "scotil", 0),
                                    ("pendulum-length", "smmotil", 1)]
    assert any(scotil_0.name in line and "unreadable" in line for line in lines)
    assert resumed["settings"] == first["settings"]


@pytest.mark.parametrize("damage, reason", [
    (lambda h: h.pop("imitation_return"), "'imitation_return' is missing"),
    (lambda h: h.update(length=h["length"][:-1]), "'length' has dtype int64 and shape"),
    (lambda h: h.update(**{"return": h["return"].astype(np.int64)}), "'return' has dtype int64"),
    (lambda h: h["return"].__setitem__(0, np.nan), "'return' is not finite"),
    (lambda h: h.update(seconds=np.array([1.0, 2.0])), "'seconds' has dtype float64 and shape (2,)"),
])
def test_saved_run_missing_or_misshapen_arrays_is_recomputed(tmp_path, damage, reason):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        first = _rp_run(tmp_path, ex, sets, methods=("smmotil",))
    path = next(tmp_path.glob("pendulum-length__smmotil__seed000__*.npz"))
    with np.load(path) as f:
        history = {k: np.array(f[k]) for k in f.files}
    damage(history)
    np.savez(path, **history)
    lines = []
    with _RpCountingExecutor() as ex:
        again = _rp_run(tmp_path, ex, sets, methods=("smmotil",), progress=lines.append)
    assert ex.submitted == [("pendulum-length", "smmotil", 0)]
    assert any(path.name in line and reason in line for line in lines), lines
    assert again["settings"] == first["settings"]


def test_saved_run_with_other_config_is_recomputed_and_both_are_kept(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil",))
    other = dataclasses.replace(_RP_TINY, episodes=4)
    with _RpCountingExecutor() as ex:
        second = _rp_run(tmp_path, ex, sets, methods=("scotil",), config=other)
    assert len(ex.submitted) == 2
    assert len(_rp_files(tmp_path)) == 4  # the 3-episode runs are not overwritten
    assert len(second["settings"]["pendulum-length"]["methods"]["scotil"]["curve_mean"]) == 4
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil",))
    assert ex.submitted == []


def test_changing_only_other_runs_inputs_recomputes_nothing(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil", "random"))
    # the constant reward is an input of the constant control only; windows feed the summary
    other = dataclasses.replace(_RP_TINY, constant_reward=0.9, final_window=1)
    with _RpCountingExecutor() as ex:
        _rp_run(tmp_path, ex, sets, methods=("scotil", "random"), config=other)
    assert ex.submitted == []


@pytest.mark.parametrize("a, b", [
    (rp.ExperimentConfig(reward_alpha=1), rp.ExperimentConfig(reward_alpha=1.0)),
    (rp.ExperimentConfig(dqn=None), rp.ExperimentConfig(dqn=dq.DQNConfig())),
    (rp.ExperimentConfig(dqn=dq.DQNConfig(seed=7)), rp.ExperimentConfig()),
    (rp.ExperimentConfig(dqn=dq.DQNConfig(lr=0.001)), rp.ExperimentConfig(dqn=dq.DQNConfig(lr=1e-3))),
])
def test_configs_equal_in_value_have_one_digest(a, b):
    assert rp.config_digest(a) == rp.config_digest(b)
    assert rp.config_digest(a, "scotil") == rp.config_digest(b, "scotil")


def test_configs_that_differ_have_different_digests():
    base = rp.ExperimentConfig()
    assert rp.config_digest(base) != rp.config_digest(dataclasses.replace(base, reward_beta=2.0))
    assert rp.config_digest(base) != rp.config_digest(
        dataclasses.replace(base, dqn=dq.DQNConfig(lr=2e-3)))
    # a field a run kind does not read leaves that kind's digest alone
    changed = dataclasses.replace(base, constant_reward=0.9)
    assert rp.config_digest(base, "scotil") == rp.config_digest(changed, "scotil")
    assert rp.config_digest(base, "constant") != rp.config_digest(changed, "constant")


def test_same_seed_gives_the_same_curve_bit_for_bit():
    sets = _rp_random_expert_set("cartpole-length")
    a = rp.run_single("cartpole-length", "smmotil", 3, _RP_TINY, sets)
    b = rp.run_single("cartpole-length", "smmotil", 3, _RP_TINY, sets)
    assert np.array_equal(a["return"], b["return"])
    assert np.array_equal(a["imitation_return"], b["imitation_return"])


def test_serial_and_pooled_sweeps_give_the_same_summary(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as ex:
        serial = _rp_run(tmp_path / "serial", ex, sets)
    pooled = _rp_run(tmp_path / "pooled", None, sets)  # the default process pool
    assert pooled["settings"] == serial["settings"]


@pytest.mark.parametrize("method", rp.METHODS)
def test_rewards_in_replay_are_imitation_rewards_not_environment_rewards(method):
    sets = _rp_random_expert_set("pendulum-length")
    config = dataclasses.replace(_RP_TINY, episodes=2)
    history, agent = rp.imitate(method, "pendulum-length", 0, config, sets)
    stored = agent.buffer.stored()["reward"]
    assert len(stored) == int(history["length"].sum()) == 400
    # Pendulum's true reward is <= 0 on every step; the imitation rewards are in (0, alpha]
    assert np.all(history["return"] < 0)
    assert np.all((stored > 0) & (stored <= config.reward_alpha))
    # replay holds float32 (DQNConfig.dtype); the history sums the float64 rewards
    assert np.isclose(stored.sum(dtype=np.float64), history["imitation_return"].sum(), rtol=1e-6)


def test_a_crashing_run_is_reported_and_does_not_lose_the_others(tmp_path):
    bad = _rp_random_expert_set("pendulum-length")
    bad = rp.ExpertSet(bad.setting, (bad.states[0][:, :2],) + bad.states[1:], bad.meta)
    with pytest.raises(RuntimeError, match=r"pendulum-length', 'scotil', 0"):
        _rp_run(tmp_path, _RpCountingExecutor(), {"pendulum-length": bad},
                methods=("scotil", "random"))
    assert len(list(tmp_path.glob("Pendulum__random__seed*.npz"))) == 2


def test_cached_expert_demonstrations_load_and_match_table_1():
    for setting in rp.SETTINGS:
        expert_set = rp.load_experts(setting)
        assert [m["params"] for m in expert_set.meta] == list(rp.expert_params(setting))
        for s, m in zip(expert_set.states, expert_set.meta):
            assert len(s) == m["demo_length"]


def test_demonstration_file_with_wrong_dimension_is_rejected(tmp_path):
    sets = _rp_random_expert_set("cartpole-mass")
    rp.save_experts(sets, tmp_path)
    assert rp.load_experts("cartpole-mass", tmp_path).digest() == sets.digest()
    broken = rp.ExpertSet(sets.setting, (sets.states[0][:, :3],) + sets.states[1:], sets.meta)
    rp.save_experts(broken, tmp_path)
    with pytest.raises(ValueError, match=r"states_0 must have shape \(T >= 1, 4\)"):
        rp.load_experts("cartpole-mass", tmp_path)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")

    def half_then_fail(f):
        f.write(b"new, half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        rp._atomic_write(path, half_then_fail)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


# ---------------------------------------------------------------------------------------
# One sweep per results dir
# ---------------------------------------------------------------------------------------
def test_second_sweep_in_the_same_results_dir_is_refused_naming_dir_and_holder(tmp_path):
    with rp._sweep_lock(tmp_path, _rp_quiet):
        with pytest.raises(RuntimeError, match=rf"process {os.getpid()}\) is running in {tmp_path}"):
            rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path,
                              config=_RP_TINY, progress=_rp_quiet)
    rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path,
                      config=_RP_TINY, progress=_rp_quiet)  # released: runs


def test_lock_left_by_a_dead_process_is_taken_over_and_says_so(tmp_path):
    (tmp_path / ".sweep.lock").write_text("999999")
    (tmp_path / "x.npz.123.tmp").write_bytes(b"half a file")
    lines = []
    rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=tmp_path,
                      config=_RP_TINY, progress=lines.append)
    assert any("taking over the lock" in line and "999999" in line for line in lines)
    assert not list(tmp_path.glob("*.tmp"))
    assert (tmp_path / ".sweep.lock").read_text() == ""


# ---------------------------------------------------------------------------------------
# Bad input: a clear error naming the argument, expected and given
# ---------------------------------------------------------------------------------------
_RP_BAD = [
    ({"settings": ["pendulum-size"]}, ValueError, r"settings must be one of .*got 'pendulum-size'"),
    ({"settings": "pendulum-length"}, TypeError, r"settings must be a list of names .*got 'pendulum-length'"),
    ({"methods": ["gail"]}, ValueError, r"methods must be one of .*got 'gail'"),
    ({"methods": ["random", "random"]}, ValueError, r"methods must be non-empty and without repeats"),
    ({"seeds": 0}, ValueError, r"seeds must be an int >= 1, got 0"),
    ({"seeds": 2.0}, TypeError, r"seeds must be an int >= 1 or a list of distinct ints >= 0, got 2.0 \(float\)"),
    ({"seeds": [1, -2]}, ValueError, r"seeds must be an int >= 0, got -2"),
    ({"seeds": [0, 0, 1]}, ValueError, r"seeds must be non-empty and without repeats .*\[0, 0, 1\]"),
    ({"seeds": []}, ValueError, r"seeds must be non-empty"),
    ({"episodes": 2.5}, TypeError, r"episodes must be an int >= 1, got 2.5 \(float\)"),
    ({"episodes": 1}, ValueError, r"final_window must be <= episodes \(1\), got 2"),
    ({"config": {"episodes": 3}}, TypeError, r"config must be an ExperimentConfig or None, got dict"),
    ({"progress": None}, TypeError, r"progress must be a callable .*got None"),
    ({"executor": "pool"}, TypeError, r"executor must be a concurrent.futures.Executor or None, got str"),
    ({"methods": ["scotil"], "expert_sets": {"pendulum-length": [np.zeros((3, 3))]}}, TypeError,
     r"expert_sets\['pendulum-length'\] must be an ExpertSet, got list"),
    ({"methods": ["scotil"], "expert_sets": [1]}, TypeError, r"expert_sets must be a dict"),
    ({"methods": ["scotil"], "expert_sets": {}}, ValueError, r"expert_sets has no demonstrations for 'pendulum-length'"),
]


@pytest.mark.parametrize("kwargs, error, match", _RP_BAD)
def test_run_experiment_rejects_bad_arguments_naming_them(tmp_path, kwargs, error, match):
    args = {"settings": ["pendulum-length"], "methods": ["random"], "seeds": 1,
            "results_dir": tmp_path, "config": _RP_TINY, "progress": _rp_quiet, **kwargs}
    with pytest.raises(error, match=match):
        rp.run_experiment(**args)
    assert not list(tmp_path.glob("*.npz"))


@pytest.mark.parametrize("kwargs, error, match", [
    ({"scotil_exact_pool": "no"}, TypeError, r"scotil_exact_pool must be a bool, got 'no'"),
    ({"scotil_exact_pool": 1}, TypeError, r"scotil_exact_pool must be a bool, got 1"),
    ({"episodes": 5}, ValueError, r"final_window must be <= episodes \(5\), got 30"),
    ({"episodes": 0}, ValueError, r"episodes must be an int >= 1, got 0"),
    ({"n_directions": 2.0}, TypeError, r"n_directions must be an int >= 1, got 2.0"),
    ({"reward_beta": -1.0}, ValueError, r"reward_beta >= 0"),
    ({"reward_alpha": float("nan")}, TypeError, r"reward_alpha must be a finite real number"),
    ({"reward_transform": "log"}, ValueError, r"reward_transform must be one of \['exp', 'negative'\], got 'log'"),
    ({"smmotil_part": "all"}, ValueError, r"smmotil_part must be one of"),
    ({"pendulum_version": "v2"}, ValueError, r"pendulum_version must be one of"),
    ({"confidence": 1.0}, ValueError, r"confidence must be in \(0, 1\), got 1.0"),
    ({"dqn": {"lr": 1e-3}}, TypeError, r"dqn must be a dqn_numpy.DQNConfig or None, got dict"),
])
def test_experiment_config_rejects_bad_fields_naming_them(kwargs, error, match):
    with pytest.raises(error, match=match):
        rp.ExperimentConfig(**kwargs)


def test_run_experiment_rejects_unwritable_results_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="results_dir .* cannot be written"):
        rp.run_experiment(["pendulum-length"], ["random"], 1, results_dir=blocker / "sub",
                          config=_RP_TINY, progress=_rp_quiet)


# ---------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------
def test_cli_rejects_bad_option_values_as_usage_errors(capsys):
    with pytest.raises(SystemExit) as exit_info:
        rp.main(["--seeds", "0", "--methods", "random"])
    assert exit_info.value.code == 2
    assert "seeds must be an int >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--seed", "3"], ["--setting", "pendulum-length"],
                                  ["--quic"]])
def test_cli_takes_no_abbreviated_options(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        rp.main(argv)
    assert exit_info.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_only_the_full_default_jobs_write_the_committed_figures():
    everything = (list(rp.SETTINGS), list(rp.RUN_KINDS))
    assert rp.cli_paths("figure3", 10, 300, *everything) == (rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert rp.cli_paths("quick", 3, 100, *everything) == (rp.RESULTS_DIR / "quick",) * 2
    assert rp.cli_paths("sensitivity", 6, 300, list(rp.SETTINGS), list(rp.SENSITIVITY)) == (
        rp.RESULTS_DIR / "full", rp.FIGURES_DIR)
    assert rp.cli_paths("sensitivity", 2, 300, list(rp.SETTINGS), list(rp.SENSITIVITY))[1] \
        != rp.FIGURES_DIR
    small = rp.cli_paths("figure3", 1, 30, ["pendulum-length"], ["random"])
    assert small[0] == small[1] and small[0].parent == rp.RESULTS_DIR
    assert small[0].name.startswith("custom-")
    assert small == rp.cli_paths("figure3", 1, 30, ["pendulum-length"], ["random"])  # resumable
    assert small != rp.cli_paths("figure3", 2, 30, ["pendulum-length"], ["random"])
    assert rp.cli_paths("figure3", 9, 300, *everything)[1] != rp.FIGURES_DIR
    assert rp.cli_paths("figure3", 1, 30, ["pendulum-length"], ["random"],
                        figures_dir="f")[1] == Path("f")


def test_small_cli_run_leaves_the_committed_figures_alone(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rp, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(rp, "FIGURES_DIR", tmp_path / "figures")
    code = rp.main(["--seeds", "1", "--episodes", "30", "--settings", "pendulum-length",
                    "--methods", "random", "--workers", "1"])
    assert code == 0
    assert not (tmp_path / "figures").exists()
    (custom,) = (tmp_path / "results").iterdir()
    assert (custom / "summary.json").exists() and (custom / "figure3.png").exists()
    assert str(custom / "summary.json") in capsys.readouterr().out


# ---------------------------------------------------------------------------------------
# Signals: real processes, each bounded to a few seconds
# ---------------------------------------------------------------------------------------
def _rp_group_members(pgid):
    """PIDs of live (non-zombie) processes in process group `pgid` (Linux /proc)."""
    members = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[2]) == pgid:
            members.append(int(pid))
    return members


def _rp_start_sweep(tmp_path):
    """A real CLI sweep (2 workers, runs of ~10 s each) in its own session, once it computes."""
    proc = subprocess.Popen(
        [sys.executable, "-u", str(_RP_REPO / "reproduce.py"), "--settings", "pendulum-length",
         "--methods", "scotil", "smmotil", "--seeds", "2", "--episodes", "300", "--workers", "2",
         "--results-dir", str(tmp_path)],
        start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    while "to compute" not in line:
        assert line, proc.stderr.read()
        line = proc.stdout.readline()
    deadline = time.monotonic() + 10
    while len(_rp_group_members(proc.pid)) < 3:  # the parent and its two workers
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.05)
    return proc


def _rp_wait_group_empty(pgid, seconds):
    deadline = time.monotonic() + seconds
    while _rp_group_members(pgid):
        if time.monotonic() > deadline:
            os.killpg(pgid, signal.SIGKILL)
            return False
        time.sleep(0.05)
    return True


_RP_LINUX = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                               reason="the signal tests read processes from Linux's /proc")


@_RP_LINUX
@pytest.mark.parametrize("signum, to_group, twice", [
    (signal.SIGINT, True, False),   # Ctrl-C in a terminal: the whole foreground group
    (signal.SIGINT, True, True),    # Ctrl-C twice
    (signal.SIGTERM, False, False),  # kill PID of the parent only
])
def test_signal_stops_the_sweep_within_5_s_with_one_line_and_no_worker_left(
        tmp_path, signum, to_group, twice):
    proc = _rp_start_sweep(tmp_path)
    start = time.monotonic()
    send = (lambda: os.killpg(proc.pid, signum)) if to_group else (lambda: proc.send_signal(signum))
    send()
    if twice:
        time.sleep(0.05)
        send()
    try:
        _, err = proc.communicate(timeout=5)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert time.monotonic() - start < 5
    # a second Ctrl-C during the interpreter's exit ends it by the signal itself (-2)
    assert proc.returncode in ((128 + signum, -signum) if twice else (128 + signum,))
    assert "Traceback" not in err
    if not twice:
        assert err.strip().count("\n") == 0, err
        assert f"0 of 4 runs are saved in {tmp_path}; run the same command again to resume" in err
    assert _rp_wait_group_empty(proc.pid, 3), "a worker outlived the stopped sweep"
    assert not list(tmp_path.glob("*.tmp"))


@_RP_LINUX
def test_workers_end_within_seconds_when_the_parent_is_killed(tmp_path):
    proc = _rp_start_sweep(tmp_path)
    proc.kill()  # SIGKILL: no handler runs in the parent
    proc.wait(timeout=5)
    assert _rp_wait_group_empty(proc.pid, 5), "a worker outlived its killed parent by > 5 s"


# ---------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------
def test_moving_average_is_the_trailing_mean():
    x = np.array([1.0, 3.0, 5.0, 7.0, 9.0])
    assert np.allclose(rp.moving_average(x, 3), [1.0, 2.0, 3.0, 5.0, 7.0])


def test_bootstrap_interval_covers_a_known_difference():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 0.1, 50), rng.normal(0.0, 0.1, 50)
    out = rp.bootstrap_difference(a, b, 2000, 0.95, np.random.default_rng(1))
    assert out["ci_low"] < out["difference"] < out["ci_high"]
    assert 0.9 < out["ci_low"] and out["ci_high"] < 1.1
    assert out["welch_t"] > 30 and 90 < out["welch_df"] < 99


def test_spread_ratio_interval_covers_the_true_ratio_of_synthetic_groups():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.0, 3.0, 400), rng.normal(5.0, 1.0, 400)
    out = rp.spread_ratio(a, b, 4000, 0.95, np.random.default_rng(1))
    assert out["ci_low"] < 3.0 < out["ci_high"] and out["ci_low"] > 2.5
    assert math.isclose(out["ratio"], a.std(ddof=1) / b.std(ddof=1), rel_tol=1e-12)
    same = rp.spread_ratio(b, rng.normal(0.0, 1.0, 400), 4000, 0.95, np.random.default_rng(1))
    assert same["ci_low"] < 1.0 < same["ci_high"]


def test_instability_is_the_mean_absolute_change_over_the_second_half():
    returns = np.r_[np.linspace(-1000, 0, 50), 10 * (-1.0) ** np.arange(50)]
    assert rp.instability(returns) == pytest.approx(20.0 * 49 / 49)
    assert rp.instability(np.full(8, 3.0)) == 0.0
    assert rp.instability([0.0, 100.0, 5.0, 5.0, 5.0, 6.0]) == pytest.approx(0.5)


def test_summary_tests_the_variance_claim_on_runs_with_known_spread():
    rng = np.random.default_rng(0)
    seeds, config = list(range(8)), dataclasses.replace(_RP_TINY, episodes=40, bootstrap_samples=2000)
    results = {}
    for s in seeds:  # SCOTIL: wide across seeds and jumpy; SMMOTIL: tight and smooth
        results["pendulum-length", "scotil", s] = {
            "return": rng.normal(0, 50) + 30 * (-1.0) ** np.arange(40),
            "imitation_return": np.ones(40), "length": np.full(40, 200)}
        results["pendulum-length", "smmotil", s] = {
            "return": rng.normal(0, 5) + np.zeros(40),
            "imitation_return": np.ones(40), "length": np.full(40, 200)}
    entry = rp.summarize(results, ["pendulum-length"], ["scotil", "smmotil"], seeds,
                         config)["settings"]["pendulum-length"]
    claim = entry["variance_claim"]
    assert claim["spread_ratio_scotil_over_smmotil"]["ci_low"] > 1.0
    assert claim["spread_ratio_scotil_over_smmotil"]["verdict"].startswith("SCOTIL more variable")
    jumps = claim["instability_scotil_minus_smmotil"]
    assert jumps["scotil_mean"] == pytest.approx(60.0) and jumps["smmotil_mean"] == 0.0
    assert jumps["verdict"].startswith("SCOTIL more variable")


def test_normaliser_is_the_better_true_reward_run():
    seeds, ep = [0, 1], 3
    base = {"imitation_return": np.ones(ep), "length": np.full(ep, 10)}
    results = {("CartPole", "random", s): {**base, "return": np.full(ep, 10.0)} for s in seeds}
    results.update({("CartPole", "true_reward", s): {**base, "return": np.full(ep, 110.0)}
                    for s in seeds})
    results.update({("CartPole", "true_reward_matched", s): {**base, "return": np.full(ep, 160.0)}
                    for s in seeds})
    results.update({("cartpole-length", "scotil", s): {**base, "return": np.full(ep, 85.0)}
                    for s in seeds})
    entry = rp.summarize(results, ["cartpole-length"],
                         ["scotil", "true_reward", "true_reward_matched", "random"], seeds,
                         _RP_TINY)["settings"]["cartpole-length"]
    assert entry["normaliser"] == "true_reward_matched"
    assert entry["methods"]["scotil"]["normalised_score"] == pytest.approx(0.5)
    assert entry["methods"]["true_reward"]["normalised_score"] == pytest.approx(2 / 3)


def test_matched_true_reward_control_on_cartpole_is_the_constant_control_exactly():
    config = dataclasses.replace(_RP_TINY, episodes=4, constant_reward=0.6,
                                 dqn=dq.DQNConfig(learning_starts=40))
    matched = rp.control("true_reward_matched", "CartPole", 1, config)
    constant = rp.control("constant", "CartPole", 1, config)
    unscaled = rp.control("true_reward", "CartPole", 1, config)
    assert np.array_equal(matched["return"], constant["return"])
    assert np.array_equal(matched["loss"], constant["loss"], equal_nan=True)
    assert not np.array_equal(matched["loss"], unscaled["loss"], equal_nan=True)


def test_tiny_sensitivity_study_writes_the_table_json_and_figure(tmp_path):
    sets = {"pendulum-length": _rp_random_expert_set("pendulum-length")}
    config = dataclasses.replace(_RP_TINY, episodes=4)
    with _RpCountingExecutor() as ex:
        study = rp.run_sensitivity(["pendulum-length"], ["default", "beta=5", "imitation reward"],
                                   2, executor=ex, results_dir=tmp_path, config=config,
                                   expert_sets=sets, progress=_rp_quiet)
    assert len(ex.submitted) == 8  # default and beta=5, 2 methods, 2 seeds; the third reuses
    cells = study["cells"]["pendulum-length"]
    assert list(cells) == ["default", "beta=5", "imitation reward"]
    for t in cells.values():
        assert t["ci_low"] <= t["difference"] <= t["ci_high"]
    assert cells["default"]["difference"] != cells["imitation reward"]["difference"]
    on_disk = json.loads((tmp_path / "sensitivity.json").read_text())
    assert on_disk["cells"] == json.loads(json.dumps(study["cells"]))
    assert (tmp_path / "sensitivity.png").stat().st_size > 1000
    table = rp.format_sensitivity(study).splitlines()
    assert len(table) == 2 + 3 and table[2].startswith("| pendulum-length | default | ")
    with _RpCountingExecutor() as ex:  # resumable: nothing to compute the second time
        again = rp.run_sensitivity(["pendulum-length"], ["default", "beta=5", "imitation reward"],
                                   2, executor=ex, results_dir=tmp_path, config=config,
                                   expert_sets=sets, progress=_rp_quiet)
    assert ex.submitted == [] and again["cells"] == study["cells"]


def test_animation_writes_a_gif_with_one_frame_per_stride_that_opens(tmp_path):
    image = pytest.importorskip("PIL.Image", reason="Pillow (a matplotlib dependency) reads GIFs")
    rng = np.random.default_rng(0)
    long, short = rng.normal(size=(9, 4)), rng.normal(size=(3, 4))
    path = tmp_path / "cartpole.gif"
    n = rp.animate([long, short], "CartPole", [0.5, 1.0], ["a", "b"], path, stride=2)
    assert n == 5
    with image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 5
    angle = np.linspace(0, 2 * np.pi, 6)
    pendulum = np.c_[np.cos(angle), np.sin(angle), np.zeros(6)]
    assert rp.animate([pendulum], "Pendulum", [1.0], ["p"], tmp_path / "p.gif", stride=1) == 6
    assert not list(tmp_path.glob("*.tmp.gif"))


# =========================================================================================
# 5. benchmarks.py and experiments.ipynb
# =========================================================================================
def test_benchmark_table_has_a_finite_positive_ratio_for_every_measured_peer():
    import benchmarks

    rows = benchmarks.run(tiny=True)
    items = [r["item"] for r in rows]
    assert len(items) == len(set(items)) >= 10
    for r in rows:
        assert set(r) == {"item", "ours_us", "peer_us", "ratio", "target", "meets", "note"}
        assert math.isfinite(r["ours_us"]) and r["ours_us"] > 0
        if r["peer_us"] is None:  # a skipped peer, or a row with an absolute target
            assert r["ratio"] is None
            assert r["note"].startswith("skipped") == (r["meets"] is None)
        else:
            assert math.isfinite(r["ratio"]) and r["ratio"] > 0
            assert math.isclose(r["ratio"], r["peer_us"] / r["ours_us"], rel_tol=1e-12)
    assert len(benchmarks.format_table(rows).splitlines()) == len(rows) + 1


def test_notebook_runs_in_quick_mode_without_a_cell_error():
    nbformat = pytest.importorskip("nbformat", reason="nbformat runs the notebook in the tests")
    nbclient = pytest.importorskip("nbclient", reason="nbclient runs the notebook in the tests")
    pytest.importorskip("ipykernel", reason="the notebook needs a real Jupyter kernel")
    nb = nbformat.read(_RP_REPO / "experiments.ipynb", as_version=4)
    switch = next(c for c in nb.cells if c.cell_type == "code")
    assert "QUICK = False" in switch.source
    switch.source = switch.source.replace("QUICK = False", "QUICK = True", 1)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(_RP_REPO)}})
    client.execute()  # raises CellExecutionError naming the cell on any error
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 8
