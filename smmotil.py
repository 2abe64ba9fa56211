"""Sliced (multi-marginal) optimal-transport imitation rewards, SCOTIL and SMMOTIL, in NumPy.

Reference implementation of [1], Sec. 2-4, with the equations corrected as listed in the
README and ``shared/notes/math.md`` (each function's docstring names the erratum it fixes).

Paper map (equation / section -> function)
    Eq. (2)  1D W2^2 of sorted atoms       -> w2_1d_costs (per-atom, any sizes and weights)
    Eq. (1)  sliced W2^2, Monte Carlo      -> sample_directions, sliced_w2_squared
    Eq. (5)  SCOTIL per-state cost         -> sliced_w2_costs
    Sec. 3.1 concatenate-and-subsample     -> concatenate_and_subsample
    Eq. (3)  1D multi-marginal MW^2        -> barycentric_cost, multimarginal_cost
    Eq. (4)  sliced multi-marginal SMW^2   -> sliced_mw2_squared
    Eq. (6)  SMMOTIL per-state cost        -> sliced_mw2_costs, barycenter_w2_costs
    Sec. 3.3 cost -> RL reward, states     -> cost_to_reward, Standardizer
    ---- the experiment (needs envs.py and dqn_numpy.py) -----------------------------------
    Sec. 4 / Table 1, experts and demos    -> train_expert, ensure_experts, load_experts
    Sec. 3.3, DQN on episode-end rewards   -> imitation_reward_fn, imitate (controls: control)
    Figure 3, 4 panels x 10 seeds          -> run_experiment, summarize, plot_figure3
    command line                           -> main (``python smmotil.py [--quick] --help``)

Notation
    θ (theta)  (K, d) unit directions θ_k on S^{d-1}
    K          number of slices (paper: 50)
    T / n      atoms of a trajectory: expert T_p, agent n (paper: T = 200; n < T when
               a CartPole episode terminates early); each atom has mass 1/T_p or 1/n
    P          number of experts (paper: 5); d the state dimension
    λ (lam)    weights λ_0..λ_P of the P+1 measures, agent first (λ_a = λ_0), on the simplex

Run: ``python smmotil.py --quick`` (or the full ``python smmotil.py``).  Test (as CI does):
``python -m pytest -q --doctest-modules test_smmotil.py smmotil.py envs.py dqn_numpy.py benchmarks.py``.

References (numbered as in the README; [7]-[14] are cited in dqn_numpy.py and envs.py)
    [1] On combining expert demonstrations in imitation learning via optimal transport
        (the paper, ``paper/combining_experts_ot.tex``).
    [2] Cohen, Kumar, Deisenroth. Sliced multi-marginal optimal transport.
        arXiv:2102.07115, 2021.
    [3] Dadashi, Hussenot, Geist, Pietquin. Primal Wasserstein imitation learning.
        arXiv:2006.04678, 2020 (ICLR 2021).
    [4] Kolouri, Pope, Martin, Rohde. Sliced Wasserstein auto-encoders. ICLR 2019.
    [5] Bonneel, Rabin, Peyre, Pfister. Sliced and Radon Wasserstein barycenters of
        measures. JMIV 51(1):22-45, 2015.
    [6] Flamary et al. POT: Python Optimal Transport. JMLR 22(78):1-8, 2021.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import functools
import hashlib
import json
import numbers
import operator
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# The experiment half needs the two sibling files.  A student who copies this file
# alone for the optimal-transport functions needs only numpy: without the siblings
# those functions still work and the experiment functions raise a clear ImportError.
try:
    import dqn_numpy
    import envs
except ImportError as _missing:  # pragma: no cover - exercised only in a lone copy
    dqn_numpy = envs = None
    _MISSING_SIBLINGS = _missing

__all__ = [
    "DIRECTION_NORM_TOL",
    "WEIGHT_SUM_TOL",
    "REWARD_ALPHA",
    "REWARD_BETA",
    "STD_FLOOR",
    "sample_directions",
    "w2_1d_costs",
    "sliced_w2_costs",
    "sliced_w2_squared",
    "concatenate_and_subsample",
    "barycentric_cost",
    "multimarginal_cost",
    "sliced_mw2_costs",
    "sliced_mw2_squared",
    "barycenter_w2_costs",
    "cost_to_reward",
    "Standardizer",
    "SETTINGS",
    "METHODS",
    "CONTROLS",
    "ExpertConfig",
    "ExperimentConfig",
    "ExpertSet",
    "expert_params",
    "train_expert",
    "ensure_experts",
    "load_experts",
    "save_experts",
    "imitation_reward_fn",
    "imitate",
    "control",
    "run_single",
    "config_digest",
    "run_experiment",
    "summarize",
    "plot_figure3",
    "format_experts",
    "format_verdict",
    "main",
]

# ---------------------------------------------------------------------------------------
# Constants
# ---------------------------------------------------------------------------------------

DIRECTION_NORM_TOL = 1e-9
"""Largest accepted | ||theta_k|| - 1 |; normalising a Gaussian vector gives ~1e-16."""

WEIGHT_SUM_TOL = 1e-9
"""Largest accepted | sum(weights) - 1 | for measure weights lambda and atom weights."""

REWARD_ALPHA = 1.0
"""alpha in r = alpha * exp(-beta * n * c): reward of a perfectly matched state (r in (0, alpha])."""

REWARD_BETA = 1.0
"""beta in r = alpha * exp(-beta * n * c); n*c ~ squared shift in std units (see cost_to_reward)."""

STD_FLOOR = 1e-6
"""Smallest per-coordinate std used by Standardizer; guards a coordinate constant over all experts."""


# ---------------------------------------------------------------------------------------
# Input validation (every public function validates; messages name argument, expected, got)
# ---------------------------------------------------------------------------------------


def _real_array(x, name):
    """Return ``x`` as a float64 ndarray; TypeError unless its dtype is real numeric."""
    arr = x if isinstance(x, np.ndarray) else np.asarray(x)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _check_finite(arr, name):
    if not np.isfinite(arr).all():
        bad = int(arr.size - np.count_nonzero(np.isfinite(arr)))
        raise ValueError(f"{name} must contain only finite values, got {bad} NaN/inf entries")


def _states(x, name, d=None, d_name="theta"):
    """Validate a point cloud: finite float array of shape (n, d), n >= 1, d >= 1."""
    arr = _real_array(x, name)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must have shape (n, d) with n >= 1 and d >= 1, got shape {arr.shape}")
    if d is not None and arr.shape[1] != d:
        raise ValueError(f"{name} must have d = {d} columns to match {d_name}, got shape {arr.shape}")
    _check_finite(arr, name)
    return arr


def _directions(theta, name="theta"):
    """Validate directions: finite (K, d), K >= 1, every row a unit vector."""
    arr = _real_array(theta, name)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must have shape (K, d) with K >= 1 and d >= 1, got shape {arr.shape}")
    _check_finite(arr, name)
    norms = np.sqrt(np.einsum("kd,kd->k", arr, arr))
    worst = float(np.max(np.abs(norms - 1.0)))
    if worst > DIRECTION_NORM_TOL:
        raise ValueError(
            f"{name} rows must be unit vectors (| ||theta_k|| - 1 | <= {DIRECTION_NORM_TOL}), "
            f"got a row with norm {float(norms[np.argmax(np.abs(norms - 1.0))])!r}"
        )
    return arr


def _simplex(w, size, name):
    """Validate weights: finite, shape (size,), >= 0, summing to 1 within WEIGHT_SUM_TOL."""
    arr = _real_array(w, name)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {arr.shape}")
    _check_finite(arr, name)
    if np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got minimum {float(arr.min())!r}")
    total = float(arr.sum())
    if abs(total - 1.0) > WEIGHT_SUM_TOL:
        raise ValueError(f"{name} must sum to 1 (within {WEIGHT_SUM_TOL}), got sum {total!r}")
    return arr


def _positive_int(value, name, minimum=1):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    value = operator.index(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def _generator(rng, name="rng"):
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{name} must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _expert_list(experts, d, name="experts", d_name="theta"):
    """Validate a non-empty sequence of (T_p, d) arrays (a 3D array counts as P arrays)."""
    if isinstance(experts, np.ndarray):
        if experts.ndim != 3:
            raise ValueError(
                f"{name} must be a list of (T_p, d) arrays or one (P, T, d) array, "
                f"got an array of shape {experts.shape} (wrap a single expert in a list)"
            )
        experts = list(experts)
    elif not isinstance(experts, (list, tuple)):
        raise TypeError(f"{name} must be a list or tuple of (T_p, d) arrays, got {type(experts).__name__}")
    if len(experts) == 0:
        raise ValueError(f"{name} must contain at least one expert array, got an empty {type(experts).__name__}")
    return [_states(e, f"{name}[{p}]", d, d_name) for p, e in enumerate(experts)]


def _values_1d(x, name, batch=None):
    """Validate 1D measure support values: shape (n,) or (K, n) with n >= 1, finite."""
    arr = _real_array(x, name)
    if arr.ndim not in (1, 2) or arr.shape[-1] < 1 or (arr.ndim == 2 and arr.shape[0] < 1):
        raise ValueError(f"{name} must have shape (n,) or (K, n) with n >= 1, got shape {arr.shape}")
    if batch is not None and arr.shape[:-1] != batch:
        raise ValueError(f"{name} must have leading shape {batch} like the first measure, got shape {arr.shape}")
    _check_finite(arr, name)
    return arr


# ---------------------------------------------------------------------------------------
# Projections (paper Eq. 1)
# ---------------------------------------------------------------------------------------


def sample_directions(K, d, rng):
    r"""Draw K directions i.i.d. uniform on the unit sphere :math:`S^{d-1}`.

    :math:`\theta_k = g_k / \lVert g_k \rVert` with :math:`g_k \sim \mathcal N(0, I_d)`; the
    Gaussian is rotation invariant, so :math:`\theta_k` is uniform on the sphere [4, 5]. These
    are the Monte Carlo nodes of the sliced integrals, paper Eq. (1) and (4). Paper Eq. (1)
    writes the node :math:`\theta_k` inside the integral over :math:`\theta`; the estimator
    is the average over these K draws.

    Parameters
    ----------
    K : int
        Number of slices, K >= 1 (paper: 50).
    d : int
        State dimension, d >= 1.
    rng : numpy.random.Generator
        Source of randomness (no global state).

    Returns
    -------
    theta : ndarray, shape (K, d)
        Unit row vectors.

    Notes
    -----
    Fresh directions each episode give an unbiased estimate of SW2^2 / SMW^2; fixed
    directions give a lower-variance but biased one. The caller decides by passing ``rng``.

    Examples
    --------
    >>> theta = sample_directions(50, 4, np.random.default_rng(0))
    >>> print(theta.shape == (50, 4) and bool(np.allclose(np.linalg.norm(theta, axis=1), 1.0)))
    True
    """
    K = _positive_int(K, "K")
    d = _positive_int(d, "d")
    rng = _generator(rng)
    g = rng.standard_normal((K, d))
    norms = np.linalg.norm(g, axis=1, keepdims=True)
    if np.any(norms == 0.0):  # probability zero; refuse rather than return a non-unit row
        raise ValueError("sample_directions drew an all-zero Gaussian vector; draw again with another rng state")
    return g / norms


# ---------------------------------------------------------------------------------------
# One dimension, two measures (paper Eq. 2)
# ---------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=512)
def _uniform_segments(sizes):
    """Comonotone coupling of uniform 1D measures with ``sizes`` atoms (sorted ranks).

    The merged breakpoints are the union of {i / n_p}; IEEE division is correctly rounded,
    so equal rationals give identical doubles and merge exactly (distinct breakpoints differ
    by >= 1/(n_p n_q), far above one ulp for sizes below ~1e7). Segment l = (q_{l-1}, q_l]
    has mass q_l - q_{l-1} > 0 and uses rank idx[p, l] of measure p.

    Returns (masses (L,), idx (M, L) int), both read-only (cached per ``sizes``).
    """
    cums = [np.arange(1, n + 1) / n for n in sizes]
    q = np.unique(np.concatenate(cums))  # (L,), q[-1] == 1.0
    masses = np.diff(q, prepend=0.0)  # (L,)
    idx = np.stack([np.searchsorted(c, q, side="left") for c in cums])  # first rank with cum >= q_l
    for a in (masses, idx):
        a.setflags(write=False)
    return masses, idx


def _merged_segments(A, B):
    """North-west-corner plan of two batched cumulative-weight arrays A (K, n), B (K, m).

    Segment l = (q_{l-1}, q_l] of the merged breakpoints q carries mass q_l - q_{l-1}
    = pi_{ij} = max(0, min(A_i, B_j) - max(A_{i-1}, B_{j-1})); its atoms are i = number of
    A-breakpoints before l, j likewise. Returns masses (K, L), i (K, L), j (K, L).
    """
    n = A.shape[1]
    q_all = np.concatenate([A, B], axis=1)  # (K, n + m)
    order = np.argsort(q_all, axis=1, kind="stable")
    q = np.take_along_axis(q_all, order, axis=1)
    masses = np.diff(q, axis=1, prepend=0.0)
    from_a = order < n
    i = np.cumsum(from_a, axis=1) - from_a  # exclusive count: A-breakpoints strictly before l
    j = np.cumsum(~from_a, axis=1) - ~from_a
    # rounding can leave A[-1] != B[-1]; the tail segment (mass ~1e-16) belongs to the last atoms
    np.minimum(i, n - 1, out=i)
    np.minimum(j, B.shape[1] - 1, out=j)
    return masses, i, j


def _w2_sorted_costs_uniform(xs, ys):
    """Per-rank W2^2 costs (K, n) of uniform sorted xs (K, n) against uniform sorted ys (K, m).

    Returns (costs (K, n) by rank of x) in the equal-size case, else (segment costs (K, L),
    rank index (L,)) for the caller to accumulate.
    """
    n, m = xs.shape[1], ys.shape[1]
    if n == m:
        return (xs - ys) ** 2 / n, None  # (K, n): rank r matched with rank r, mass 1/n
    masses, idx = _uniform_segments((n, m))
    seg = masses * (xs[:, idx[0]] - ys[:, idx[1]]) ** 2  # (K, L)
    return seg, idx[0]


def w2_1d_costs(x, y, x_weights=None, y_weights=None):
    r"""Per-atom squared 2-Wasserstein costs between two 1D discrete measures, batched.

    For :math:`\mu = \sum_i a_i \delta_{x_i}` and :math:`\nu = \sum_j b_j \delta_{y_j}` the
    monotone (north-west-corner) plan between the sorted atoms with cumulative weights
    :math:`A_i, B_j` is :math:`\pi_{(i)(j)} = \max(0, \min(A_i, B_j) - \max(A_{i-1}, B_{j-1}))`,
    and atom :math:`x_i` (in its given order) gets

    .. math:: c_i = \sum_j \pi_{ij} (x_i - y_j)^2, \qquad \sum_i c_i = W_2^2(\mu, \nu).

    Equal sizes with uniform weights reduce to paper Eq. (2) (correct as written, for
    equal sizes only): :math:`c_t = \frac1T (x_t - y_{(\rho(t))})^2` with :math:`\rho(t)`
    the rank of :math:`x_t`. The extension to unequal sizes and weights is needed by agent
    episodes shorter than the experts'. Each row of a 2D input is an independent problem
    (e.g. one projection).

    Parameters
    ----------
    x : array_like, shape (n,) or (K, n)
        Support of the first measure (the one whose atoms receive the costs).
    y : array_like, shape (m,) or (K, m)
        Support of the second measure; same leading shape as ``x``.
    x_weights, y_weights : array_like, shape (n,) / (m,), optional
        Atom weights on the simplex, shared by all K rows; uniform if None.

    Returns
    -------
    costs : ndarray, same shape as ``x``
        :math:`c_i \ge 0`; the sum over the last axis is :math:`W_2^2` (squared, no root),
        the quantity POT's ``ot.emd2_1d`` returns [6].

    Notes
    -----
    In 1D the monotone rearrangement is optimal for every convex cost of x - y, so sorting
    replaces a linear program. Uniform weights take the exact path (breakpoints i/n merged
    without rounding error); arbitrary weights merge the cumulative sums with one stable
    argsort per batch, vectorised over K (no Python loop over K or atoms).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x, y = rng.normal(size=7), rng.normal(size=4)
    >>> c = w2_1d_costs(x, y)
    >>> q = np.linspace(0, 1, 4 * 7 + 1)[:-1] + 0.5 / 28   # W2^2 = int_0^1 (F^-1 - G^-1)^2
    >>> ref = np.mean((np.sort(x)[(q * 7).astype(int)] - np.sort(y)[(q * 4).astype(int)]) ** 2)
    >>> print(bool(np.isclose(c.sum(), ref)) and bool(np.all(c >= 0)))
    True
    """
    x = _values_1d(x, "x")
    y = _values_1d(y, "y", batch=x.shape[:-1])
    n, m = x.shape[-1], y.shape[-1]
    a = None if x_weights is None else _simplex(x_weights, n, "x_weights")
    b = None if y_weights is None else _simplex(y_weights, m, "y_weights")
    squeeze = x.ndim == 1
    X, Y = np.atleast_2d(x), np.atleast_2d(y)  # (K, n), (K, m)
    K = X.shape[0]
    order = np.argsort(X, axis=1)
    xs = np.take_along_axis(X, order, axis=1)
    if a is None and b is None:
        ys = np.sort(Y, axis=1)
        seg, ranks = _w2_sorted_costs_uniform(xs, ys)
        if ranks is None:
            out = np.empty_like(X)
            np.put_along_axis(out, order, seg, axis=1)
        else:
            flat = (order[:, ranks] + n * np.arange(K)[:, None]).ravel()
            out = np.bincount(flat, weights=seg.ravel(), minlength=K * n).reshape(K, n)
    else:
        a = np.full(n, 1.0 / n) if a is None else a
        b = np.full(m, 1.0 / m) if b is None else b
        order_y = np.argsort(Y, axis=1)
        ys = np.take_along_axis(Y, order_y, axis=1)
        A = np.cumsum(a[order], axis=1)  # (K, n) cumulative weights in sorted order
        B = np.cumsum(b[order_y], axis=1)  # (K, m)
        masses, i, j = _merged_segments(A, B)
        seg = masses * (np.take_along_axis(xs, i, axis=1) - np.take_along_axis(ys, j, axis=1)) ** 2
        flat = (np.take_along_axis(order, i, axis=1) + n * np.arange(K)[:, None]).ravel()
        out = np.bincount(flat, weights=seg.ravel(), minlength=K * n).reshape(K, n)
    return out[0] if squeeze else out


# ---------------------------------------------------------------------------------------
# Sliced W2 and SCOTIL (paper Eq. 1, 5; Sec. 3.1)
# ---------------------------------------------------------------------------------------


def _sliced_w2_state_costs(agent, expert, theta):
    """Unvalidated core of sliced_w2_costs: (n,) mean over K of per-atom 1D costs."""
    K, n = theta.shape[0], agent.shape[0]
    u = theta @ agent.T  # (K, n) projections u^k_t = <s_t, theta_k>
    order = np.argsort(u, axis=1)  # rho_k^{-1}: rank -> time
    us = np.sort(u, axis=1)  # sorting again is cheaper than a gather (measured ~20 vs ~33 us)
    vs = np.sort(theta @ expert.T, axis=1)  # (K, m)
    seg, ranks = _w2_sorted_costs_uniform(us, vs)
    atoms = order if ranks is None else order[:, ranks]  # time index of each cost entry
    return np.bincount(atoms.ravel(), weights=seg.ravel(), minlength=n) / K


def sliced_w2_costs(agent, expert, theta):
    r"""SCOTIL per-state costs: per-state share of the Monte Carlo sliced W2^2.

    .. math:: c_t = \frac1K \sum_{k=1}^K c^{(k)}_t, \qquad
              \sum_{t=1}^n c_t = \frac1K \sum_k W_2^2(\theta_k\#\mu^a, \theta_k\#\mu^e)
              = \widehat{SW}_2^2(\mu^a, \mu^e),

    where :math:`c^{(k)}_t` is the 1D per-atom cost of :func:`w2_1d_costs` of the agent
    projection :math:`u^k_t = \langle s_t, \theta_k \rangle` against the projected expert
    atoms; for n = m, :math:`c^{(k)}_t = \frac1n (u^k_t - v^k_{(\rho_k(t))})^2`.

    Paper Eq. (5), corrected: the gap is squared (the paper's :math:`|\cdot|` sums to
    SW1, not SW2^2); each term carries the atom mass 1/n (without it the sum is n SW2^2);
    the matched expert index depends on the direction, :math:`\eta_{k,t}`, not
    :math:`\eta_{p,t}`; for m != n an agent atom shares its mass among several expert atoms
    (north-west-corner plan), as a CartPole agent that falls after n < T steps needs.

    Parameters
    ----------
    agent : array_like, shape (n, d)
        Agent states in time order, atoms of mass 1/n.
    expert : array_like, shape (m, d)
        Expert atoms of mass 1/m, any m (e.g. from :func:`concatenate_and_subsample`).
    theta : array_like, shape (K, d)
        Unit directions (:func:`sample_directions`).

    Returns
    -------
    costs : ndarray, shape (n,)
        :math:`c_t \ge 0`, in the agent's time order; ``costs.sum()`` equals
        :func:`sliced_w2_squared`. Costs, not rewards: see :func:`cost_to_reward`.

    Notes
    -----
    Vectorised over directions: one matmul, one argsort and two sorts of (K, n)/(K, m)
    arrays, one bincount; no Python loop over K or states.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> agent, expert = rng.normal(size=(30, 3)), rng.normal(size=(45, 3))
    >>> theta = sample_directions(20, 3, rng)
    >>> c = sliced_w2_costs(agent, expert, theta)
    >>> print(c.shape == (30,) and bool(np.isclose(c.sum(), sliced_w2_squared(agent, expert, theta))))
    True
    """
    theta = _directions(theta)
    d = theta.shape[1]
    agent = _states(agent, "agent", d)
    expert = _states(expert, "expert", d)
    return _sliced_w2_state_costs(agent, expert, theta)


def sliced_w2_squared(agent, expert, theta):
    r"""Monte Carlo squared sliced 2-Wasserstein distance SW2^2 (not its square root).

    .. math:: \widehat{SW}_2^2(\mu, \nu) = \frac1K \sum_{k=1}^K
              W_2^2(\theta_k\#\mu, \theta_k\#\nu),

    paper Eq. (1) with the integral over :math:`S^{d-1}` replaced by the K given directions
    (unbiased for :math:`SW_2^2` when the directions are uniform). POT's
    ``ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2)`` returns the square
    root of this number [6].

    Parameters
    ----------
    agent : array_like, shape (n, d)
    expert : array_like, shape (m, d)
    theta : array_like, shape (K, d)

    Returns
    -------
    float
        :math:`\widehat{SW}_2^2 \ge 0`.

    Notes
    -----
    Computed per direction with the 1D closed form (sorting, Eq. 2) rather than from
    :func:`sliced_w2_costs`, so the sum-of-costs identity is a check, not a tautology.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> X = rng.normal(size=(25, 2)); theta = sample_directions(10, 2, rng)
    >>> print(bool(np.isclose(sliced_w2_squared(X, X + [3.0, 0.0], theta),
    ...                       9.0 * np.mean(theta[:, 0] ** 2))))   # translation: <b, theta>^2
    True
    """
    theta = _directions(theta)
    d = theta.shape[1]
    agent = _states(agent, "agent", d)
    expert = _states(expert, "expert", d)
    us = np.sort(theta @ agent.T, axis=1)
    vs = np.sort(theta @ expert.T, axis=1)
    n, m = us.shape[1], vs.shape[1]
    if n == m:
        return float(np.mean(np.sum((us - vs) ** 2, axis=1) / n))
    masses, idx = _uniform_segments((n, m))
    return float(np.mean(((us[:, idx[0]] - vs[:, idx[1]]) ** 2) @ masses))


def concatenate_and_subsample(demonstrations, n_atoms, rng, replace=False):
    r"""SCOTIL's expert measure: pool all expert states, draw ``n_atoms`` of them.

    The P trajectories (lengths :math:`T_p`, may differ) are concatenated into one pool of
    :math:`\sum_p T_p` atoms and ``n_atoms`` rows are drawn uniformly, without replacement
    by default; the result is used as one expert measure with atoms of mass 1/n_atoms
    (paper Sec. 3.1, "concatenation and sampling"). The paper assumes P trajectories of
    equal length t and draws t atoms; here lengths may differ and ``n_atoms`` is explicit.

    Parameters
    ----------
    demonstrations : list of array_like, each shape (T_p, d)
        Expert state trajectories (a (P, T, d) array is accepted as P trajectories).
    n_atoms : int
        Atoms to draw (paper: T = 200). Without replacement it must not exceed the pool.
    rng : numpy.random.Generator
    replace : bool, default False
        Draw with replacement.

    Returns
    -------
    ndarray, shape (n_atoms, d)
        Pooled states in the order drawn.

    Notes
    -----
    Subsampling adds variance and an upward bias relative to matching the whole pool
    (pass the concatenation itself to :func:`sliced_w2_costs` for the exact ablation).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> demos = [np.arange(6.0).reshape(3, 2), 10 + np.arange(8.0).reshape(4, 2)]
    >>> s = concatenate_and_subsample(demos, 7, rng)
    >>> pool = np.concatenate(demos)
    >>> print(bool(np.array_equal(np.sort(s, axis=0), np.sort(pool, axis=0))))   # all 7, no repeats
    True
    """
    if isinstance(demonstrations, (list, tuple)) and len(demonstrations) > 0:
        d = _states(demonstrations[0], "demonstrations[0]").shape[1]
    elif isinstance(demonstrations, np.ndarray) and demonstrations.ndim == 3:
        d = demonstrations.shape[2]
    else:
        d = None
    demos = _expert_list(demonstrations, d, "demonstrations", "demonstrations[0]")
    n_atoms = _positive_int(n_atoms, "n_atoms")
    rng = _generator(rng)
    if not isinstance(replace, (bool, np.bool_)):
        raise TypeError(f"replace must be a bool, got {type(replace).__name__} {replace!r}")
    pool = np.concatenate(demos, axis=0)  # (sum_p T_p, d)
    if not replace and n_atoms > pool.shape[0]:
        raise ValueError(
            f"n_atoms must be <= the pooled number of states {pool.shape[0]} when replace=False, got {n_atoms}"
        )
    return pool[rng.choice(pool.shape[0], size=n_atoms, replace=bool(replace))]


# ---------------------------------------------------------------------------------------
# One-dimensional multi-marginal W2 (paper Eq. 3)
# ---------------------------------------------------------------------------------------


def barycentric_cost(points, weights):
    r"""Barycentric multi-marginal cost of tuples, :math:`c = \sum_j \lambda_j (x_j - \bar x)^2`.

    With :math:`\bar x = \sum_i \lambda_i x_i` (the Euclidean barycenter of the tuple),
    :math:`c(x_0, \dots, x_P) = \tfrac12 \sum_{i,j} \lambda_i \lambda_j (x_i - x_j)^2`.
    This is the integrand of paper Eq. (3), corrected: the weights :math:`\lambda_j` belong
    to the measures (the paper's :math:`\lambda_t` is a typo) and every measure contributes
    its own term, not only :math:`x^{(p)}`.

    Parameters
    ----------
    points : array_like, shape (..., M)
        Tuples along the last axis, one value per measure.
    weights : array_like, shape (M,)
        :math:`\lambda` on the simplex.

    Returns
    -------
    ndarray, shape (...)
        :math:`c \ge 0` per tuple.

    Notes
    -----
    The pairwise form shows :math:`c` is a sum of convex functions of differences
    :math:`x_i - x_j`, which is why the comonotone (sorted) coupling is optimal in 1D.

    Examples
    --------
    >>> x, lam = np.array([0.0, 1.0, 3.0]), np.array([0.2, 0.3, 0.5])
    >>> pair = 0.5 * np.sum(lam[:, None] * lam[None, :] * (x[:, None] - x[None, :]) ** 2)
    >>> print(bool(np.isclose(barycentric_cost(x, lam), pair)))
    True
    """
    x = _real_array(points, "points")
    if x.ndim < 1 or x.shape[-1] < 1:
        raise ValueError(f"points must have shape (..., M) with M >= 1, got shape {x.shape}")
    _check_finite(x, "points")
    lam = _simplex(weights, x.shape[-1], "weights")
    return _barycentric(x, lam, axis=-1)


def _barycentric(x, lam, axis):
    """Unvalidated sum_j lam_j (x_j - xbar)^2 along ``axis`` (-1, or 1 of a (K, M, L) array)."""
    if axis == -1:
        xbar = x @ lam
        return ((x - xbar[..., None]) ** 2) @ lam
    xbar = np.matmul(lam, x)  # (K, L): lam broadcast over K contracts the measure axis
    dev = x - xbar[:, None, :]
    dev *= dev
    return np.matmul(lam, dev)


def _barycentric_overwrite(x, lam):
    """As _barycentric(x, lam, axis=1) for a (K, M, L) temporary, which it overwrites.

    In place to avoid allocating a second (K, M, L) array per call (measured: the tuple
    cost dominated SMMOTIL's time beside the sorts; see benchmarks.py).
    """
    xbar = np.matmul(lam, x)  # (K, L)
    x -= xbar[:, None, :]
    x *= x
    return np.matmul(lam, x)


def _comonotone_tuples(sorted_values):
    """Tuples of the comonotone coupling of uniform sorted measures (each (K, n_p)).

    Returns (masses, ranks0, X): X (K, M, L) tuple values per segment, masses (L,) (None:
    equal sizes, mass 1/n per rank), ranks0 (L,) rank of measure 0 in each segment (None:
    identity).
    """
    sizes = tuple(s.shape[1] for s in sorted_values)
    if len(set(sizes)) == 1:
        return None, None, np.stack(sorted_values, axis=1)
    masses, idx = _uniform_segments(sizes)
    X = np.stack([s[:, i] for s, i in zip(sorted_values, idx)], axis=1)  # (K, M, L)
    return masses, idx[0], X


def _default_weights(weights, M, name="weights"):
    return np.full(M, 1.0 / M) if weights is None else _simplex(weights, M, name)


def multimarginal_cost(measures, weights=None):
    r"""One-dimensional multi-marginal W2^2 with the barycentric cost (comonotone coupling).

    For uniform 1D measures :math:`\mu_0..\mu_P` (sizes :math:`n_p`, any) with weights
    :math:`\lambda`, let :math:`F_p^{-1}` be their quantile functions. Then

    .. math:: MW_2^2 = \int_0^1 c\big(F_0^{-1}(q), \dots, F_P^{-1}(q)\big)\, dq
              = \tfrac12 \sum_{i,j} \lambda_i \lambda_j W_2^2(\mu_i, \mu_j),

    a finite sum over the segments between merged breakpoints :math:`i / n_p`; for equal
    sizes T it is :math:`\frac1T \sum_r c(x_{0,(r)}, \dots, x_{P,(r)})`. Paper Eq. (3),
    corrected: :math:`\lambda_j` weights measure j (not :math:`\lambda_t`), the cost sums over
    every measure, and the normalisation is 1/T per rank.

    Parameters
    ----------
    measures : list of array_like, each shape (n_p,) or (K, n_p)
        At least two measures; rows of 2D inputs are K independent problems.
    weights : array_like, shape (M,), optional
        :math:`\lambda` on the simplex; uniform 1/M if None.

    Returns
    -------
    float or ndarray of shape (K,)
        :math:`MW_2^2 \ge 0`.

    Notes
    -----
    The barycentric cost equals :math:`\tfrac12\sum\lambda_i\lambda_j(x_i-x_j)^2`, a sum of
    pairwise submodular costs, so the comonotone coupling (same quantile level in every
    measure) is optimal for all pairs at once [2]; no linear program is needed.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> mus, lam = [rng.normal(size=3), rng.normal(size=4), rng.normal(size=2)], np.array([0.5, 0.3, 0.2])
    >>> pair = sum(lam[i] * lam[j] * w2_1d_costs(mus[i], mus[j]).sum() for i in range(3) for j in range(i))
    >>> print(bool(np.isclose(multimarginal_cost(mus, lam), pair)))
    True
    """
    if not isinstance(measures, (list, tuple)):
        raise TypeError(f"measures must be a list or tuple of 1D arrays, got {type(measures).__name__}")
    if len(measures) < 2:
        raise ValueError(f"measures must contain at least 2 measures, got {len(measures)}")
    first = _values_1d(measures[0], "measures[0]")
    vals = [first] + [_values_1d(m, f"measures[{p}]", first.shape[:-1]) for p, m in enumerate(measures[1:], 1)]
    lam = _default_weights(weights, len(vals))
    squeeze = first.ndim == 1
    sorted_values = [np.sort(np.atleast_2d(v), axis=1) for v in vals]
    masses, _, X = _comonotone_tuples(sorted_values)
    c = _barycentric(X, lam, axis=1)  # (K, L)
    out = c.mean(axis=1) if masses is None else c @ masses
    return float(out[0]) if squeeze else out


# ---------------------------------------------------------------------------------------
# Sliced multi-marginal W2 and SMMOTIL (paper Eq. 4, 6)
# ---------------------------------------------------------------------------------------


def _smmotil_inputs(agent, experts, theta, weights):
    theta = _directions(theta)
    d = theta.shape[1]
    agent = _states(agent, "agent", d)
    experts = _expert_list(experts, d)
    lam = _default_weights(weights, len(experts) + 1)
    return agent, experts, theta, lam


def _sliced_mw2_state_costs(agent, experts, theta, lam, part):
    """Unvalidated core: per-state SMMOTIL costs (n,) for part in {"tuple", "agent", "barycenter"}."""
    K, n = theta.shape[0], agent.shape[0]
    sizes = [n] + [e.shape[0] for e in experts]
    Z = theta @ np.concatenate([agent, *experts], axis=0).T  # (K, n + sum T_p), one matmul
    order = np.argsort(Z[:, :n], axis=1)
    if len(set(sizes)) == 1:
        X = Z.reshape(K, len(sizes), n)  # (K, P+1, n) view of the temporary Z
        X.sort(axis=2)  # in place: same-rank tuples (order was taken above)
        masses, ranks0 = None, None
    else:
        splits = np.cumsum(sizes)[:-1]
        masses, ranks0, X = _comonotone_tuples([np.sort(z, axis=1) for z in np.split(Z, splits, axis=1)])
    if part == "tuple":
        c = _barycentric_overwrite(X, lam)  # (K, L) full tuple cost; X no longer needed
    else:
        la = lam[0]
        b = np.matmul(lam[1:] / (1.0 - la), X[:, 1:])  # (K, L) expert barycenter at each quantile
        c = X[:, 0] - b
        c *= c
        if part == "agent":
            c *= la * (1.0 - la)
    if masses is None:
        c /= n
        atoms = order
    else:
        c *= masses
        atoms = order[:, ranks0]
    return np.bincount(atoms.ravel(), weights=c.ravel(), minlength=n) / K


def sliced_mw2_costs(agent, experts, theta, weights=None, part="tuple"):
    r"""SMMOTIL per-state costs from the sliced multi-marginal W2^2 of agent and experts.

    Along each direction the agent projection :math:`u^k_t` is coupled comonotonically with
    the projected experts: same rank for equal lengths, the same quantile level on the merged
    cumulative weights otherwise (segments l of mass :math:`w_l` with tuple
    :math:`(u, x_1, \dots, x_P)_l`). With :math:`\rho_k(t)` the segments of agent atom t,

    * ``part="tuple"``: :math:`C_t = \frac1K \sum_k \sum_{l \in \rho_k(t)} w_l\,
      c(u_l, x_{1,l}, \dots, x_{P,l})`, so :math:`\sum_t C_t = \widehat{SMW}_2^2(\mu^a,
      \mu_1, \dots, \mu_P)` exactly (:func:`sliced_mw2_squared`).
    * ``part="agent"``: :math:`C_t = \frac1K \sum_k \sum_l w_l\, \lambda_a(1-\lambda_a)
      (u_l - b_l)^2` with :math:`b_l = \sum_{p\ge1} \lambda_p x_{p,l} / (1-\lambda_a)` the
      expert barycenter at that quantile. Per tuple
      :math:`c = \lambda_a(1-\lambda_a)(u-b)^2 + \sum_{p\ge1}\lambda_p (x_p-b)^2` for any
      weights, and the remainder does not depend on the agent, so the sum differs from SMW^2
      by an agent-independent term.

    Paper Eq. (6), corrected: the barycenter averages the P experts with their weights
    :math:`\lambda_p/(1-\lambda_a)` (the paper's :math:`\frac1P\sum_{j=1}^{P+1}` is not a
    barycenter); the prefactor 1/(PK) is replaced by the 1/K Monte Carlo average times the
    atom mass :math:`w_l` (1/n for equal lengths) times :math:`\lambda_a(1-\lambda_a)`; the
    index :math:`\eta` depends on both the measure and the direction; the sum of costs is
    SMW^2 only for the full tuple cost, before any reward transform.

    Parameters
    ----------
    agent : array_like, shape (n, d)
    experts : list of array_like, each shape (T_p, d)
        P >= 1 expert trajectories of any lengths (a (P, T, d) array is accepted).
    theta : array_like, shape (K, d)
    weights : array_like, shape (P + 1,), optional
        :math:`\lambda` of the measures, agent first; uniform 1/(P+1) if None. ``part="agent"``
        needs :math:`\lambda_a < 1`.
    part : {"tuple", "agent"}, default "tuple"

    Returns
    -------
    costs : ndarray, shape (n,)
        :math:`C_t \ge 0` in the agent's time order.

    Notes
    -----
    The comonotone coupling is optimal for the barycentric cost in 1D [2], so per direction
    the tuples come from sorting. ``part="agent"`` carries :math:`\lambda_a(1-\lambda_a)`
    (= 5/36 ~ 0.139 for P = 5, uniform) relative to SCOTIL's units; use
    :func:`barycenter_w2_costs` to compare both methods in the same units.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> agent = rng.normal(size=(20, 3)); experts = [rng.normal(size=(T, 3)) for T in (20, 15, 26)]
    >>> theta = sample_directions(10, 3, rng)
    >>> C = sliced_mw2_costs(agent, experts, theta)
    >>> print(bool(np.isclose(C.sum(), sliced_mw2_squared([agent, *experts], theta))))
    True
    """
    if not isinstance(part, str) or part not in ("tuple", "agent"):
        raise ValueError(f"part must be 'tuple' or 'agent', got {part!r}")
    agent, experts, theta, lam = _smmotil_inputs(agent, experts, theta, weights)
    if part == "agent" and lam[0] >= 1.0:
        raise ValueError(f"weights[0] (agent) must be < 1 for part='agent' so the experts have mass, got {lam[0]!r}")
    return _sliced_mw2_state_costs(agent, experts, theta, lam, part)


def barycenter_w2_costs(agent, experts, theta, weights=None):
    r"""SMMOTIL agent cost in SCOTIL's units: per-state sliced W2^2 to the expert barycenter.

    .. math:: \frac{C^{agent}_t}{\lambda_a(1-\lambda_a)} = \frac1K \sum_k \sum_{l\in\rho_k(t)}
              w_l (u_l - b_l)^2,

    i.e. ``sliced_mw2_costs(..., part="agent") / (lam_a (1 - lam_a))``. Per direction
    :math:`b` is the quantile function of the 1D W2 barycenter of the experts with weights
    :math:`\lambda_p/(1-\lambda_a)` [5], so this is exactly :func:`w2_1d_costs` of the agent
    projection against that barycenter, averaged over directions: the per-state cost of
    paper Eq. (5) with the concatenated expert replaced by the barycenter (paper Sec. 3.2:
    "SMMOTIL minimises the sliced Wasserstein to the barycenter").

    Parameters
    ----------
    agent : array_like, shape (n, d)
    experts : list of array_like, each shape (T_p, d)
    theta : array_like, shape (K, d)
    weights : array_like, shape (P + 1,), optional
        Agent first, :math:`\lambda_a < 1`; only the expert weights' ratios matter here.

    Returns
    -------
    costs : ndarray, shape (n,)
        Sum over states = mean over directions of :math:`W_2^2(\theta_k\#\mu^a, \bar\nu_k)`.

    Notes
    -----
    SCOTIL matches the mixture of the experts, SMMOTIL the barycenter: different targets.
    Dividing by :math:`\lambda_a(1-\lambda_a)` puts both per-state costs in W2^2 units so
    one reward transform serves both.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> agent = rng.normal(size=(12, 2)); experts = [rng.normal(size=(12, 2)) for _ in range(3)]
    >>> theta = sample_directions(8, 2, rng)
    >>> bary = np.mean([np.sort(theta @ e.T, axis=1) for e in experts], axis=0)   # (K, T)
    >>> ref = w2_1d_costs(theta @ agent.T, bary).mean(axis=0)
    >>> print(bool(np.allclose(barycenter_w2_costs(agent, experts, theta), ref)))
    True
    """
    agent, experts, theta, lam = _smmotil_inputs(agent, experts, theta, weights)
    if lam[0] >= 1.0:
        raise ValueError(f"weights[0] (agent) must be < 1 so the experts have mass, got {lam[0]!r}")
    return _sliced_mw2_state_costs(agent, experts, theta, lam, "barycenter")


def sliced_mw2_squared(measures, theta, weights=None):
    r"""Monte Carlo squared sliced multi-marginal 2-Wasserstein SMW2^2 (not its root).

    .. math:: \widehat{SMW}_2^2(\mu_0, \dots, \mu_P) = \frac1K \sum_k
              MW_2^2(\theta_k\#\mu_0, \dots, \theta_k\#\mu_P),

    paper Eq. (4) with the sphere integral replaced by the K given directions; each
    :math:`MW_2^2` is :func:`multimarginal_cost` of the projections.

    Parameters
    ----------
    measures : list of array_like, each shape (n_p, d)
        At least two point clouds of any sizes (atoms of mass 1/n_p).
    theta : array_like, shape (K, d)
    weights : array_like, shape (len(measures),), optional
        :math:`\lambda`; uniform if None.

    Returns
    -------
    float
        :math:`\widehat{SMW}_2^2 \ge 0`.

    Notes
    -----
    Computed per segment of the comonotone coupling without attributing costs to agent
    atoms, so ``sliced_mw2_costs(..., part="tuple").sum()`` equal to it is a check of the
    attribution. Equivalent to :math:`\tfrac12\sum_{i,j}\lambda_i\lambda_j \widehat{SW}_2^2
    (\mu_i, \mu_j)` with the same directions.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> mus = [rng.normal(size=(T, 2)) for T in (10, 7, 13)]; theta = sample_directions(6, 2, rng)
    >>> pair = np.mean([sliced_w2_squared(mus[i], mus[j], theta) for i in range(3) for j in range(i)])
    >>> print(bool(np.isclose(sliced_mw2_squared(mus, theta), pair / 3)))   # (1/2) sum_ij lam^2 W2^2
    True
    """
    theta = _directions(theta)
    d = theta.shape[1]
    if not isinstance(measures, (list, tuple)):
        raise TypeError(f"measures must be a list or tuple of (n_p, d) arrays, got {type(measures).__name__}")
    if len(measures) < 2:
        raise ValueError(f"measures must contain at least 2 measures, got {len(measures)}")
    pts = [_states(m, f"measures[{p}]", d) for p, m in enumerate(measures)]
    lam = _default_weights(weights, len(pts))
    masses, _, X = _comonotone_tuples([np.sort(theta @ x.T, axis=1) for x in pts])
    c = _barycentric(X, lam, axis=1)  # (K, L)
    per_direction = c.mean(axis=1) if masses is None else c @ masses
    return float(per_direction.mean())


# ---------------------------------------------------------------------------------------
# From costs to RL rewards; state standardisation (paper Sec. 3.3; notes Sec. 5)
# ---------------------------------------------------------------------------------------


def cost_to_reward(costs, n, alpha=REWARD_ALPHA, beta=REWARD_BETA):
    r"""Imitation rewards :math:`r_t = \alpha \exp(-\beta\, n\, c_t)` from per-state costs.

    :math:`n c_t` undoes the 1/n atom mass, leaving a squared projected gap averaged over
    directions, of order :math:`\lVert\Delta\rVert^2/d` in standardised units; so
    :math:`\beta = 1` (default) spreads typical gaps over (0, alpha], and alpha = 1 keeps the
    reward in (0, 1]. Measured with :func:`sliced_w2_costs` (d = 4, n = m = 200, K = 50, 20
    draws, seed 0): agent and expert both N(0, I) give median n c_t = 0.021 (r = 0.98);
    the agent shifted by 0.5 / 1.0 std in every coordinate gives 0.29 / 0.98 (r = 0.75 / 0.38),
    matching E<delta, theta>^2 = delta^2. PWIL [3] uses alpha = beta = 5 on a different
    (Euclidean, sqrt(d)-scaled) cost. The paper feeds the cost itself as the reward (Eq. 5, 6), which rewards moving
    away from the experts; the transform must decrease in cost.

    Parameters
    ----------
    costs : array_like, shape (n_states,)
        Per-state costs >= 0 (e.g. :func:`sliced_w2_costs`, :func:`barycenter_w2_costs`).
    n : int
        Number of agent atoms whose mass 1/n the costs carry (normally ``len(costs)``).
    alpha : float, default REWARD_ALPHA = 1.0
        Reward at zero cost, > 0.
    beta : float, default REWARD_BETA = 1.0
        Decay rate, >= 0 (beta = 0 gives the constant-reward control r = alpha).

    Returns
    -------
    rewards : ndarray, shape (n_states,)
        In (0, alpha], strictly decreasing in cost when beta > 0.

    Notes
    -----
    Positive rewards are a survival bonus on terminating tasks (CartPole); compare against
    the constant-reward control (beta = 0). After the transform the rewards no longer sum
    to SW2^2 / SMW^2: the identities hold for the costs.

    Examples
    --------
    >>> r = cost_to_reward(np.array([0.0, 0.01, 0.02]), n=100)
    >>> print(bool(np.allclose(r, np.exp(-np.array([0.0, 1.0, 2.0])))))
    True
    """
    c = _real_array(costs, "costs")
    if c.ndim != 1:
        raise ValueError(f"costs must have shape (n_states,), got shape {c.shape}")
    _check_finite(c, "costs")
    if c.size and np.any(c < 0):
        raise ValueError(f"costs must be >= 0, got minimum {float(c.min())!r}")
    n = _positive_int(n, "n")
    for name, value, lo_ok in (("alpha", alpha, False), ("beta", beta, True)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
        if not np.isfinite(value) or value < 0 or (value == 0 and not lo_ok):
            raise ValueError(f"{name} must be finite and {'>= 0' if lo_ok else '> 0'}, got {value!r}")
    return float(alpha) * np.exp(-float(beta) * n * c)


@dataclasses.dataclass(frozen=True, eq=False)
class Standardizer:
    r"""Affine state map :math:`z = (s - m) / \max(\sigma, \sigma_{min})` fitted on expert states.

    Fit on the pooled states of all experts (notes Sec. "Notation"), then apply the same
    map to agent and expert states so that every coordinate weighs alike on the directions.
    Build with :meth:`fit`; the constructor validates given statistics.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> demos = [rng.normal(3.0, 2.0, size=(50, 2)), rng.normal(-1.0, 0.5, size=(30, 2))]
    >>> z = Standardizer.fit(demos).transform(np.concatenate(demos))
    >>> print(bool(np.allclose(z.mean(axis=0), 0.0) and np.allclose(z.std(axis=0), 1.0)))
    True
    """

    mean: np.ndarray
    """Per-coordinate mean of the pooled expert states, shape (d,)."""
    std: np.ndarray
    """Per-coordinate population std (ddof = 0) of the pooled states, shape (d,), before flooring."""
    std_floor: float = STD_FLOOR
    """Divisor floor: coordinates with std < std_floor are divided by std_floor (see ``floored``)."""

    def __post_init__(self):
        mean = _real_array(self.mean, "mean")
        std = _real_array(self.std, "std")
        if mean.ndim != 1 or mean.shape[0] < 1:
            raise ValueError(f"mean must have shape (d,) with d >= 1, got shape {mean.shape}")
        if std.shape != mean.shape:
            raise ValueError(f"std must have shape {mean.shape} like mean, got shape {std.shape}")
        _check_finite(mean, "mean")
        _check_finite(std, "std")
        if np.any(std < 0):
            raise ValueError(f"std must be >= 0, got minimum {float(std.min())!r}")
        if isinstance(self.std_floor, bool) or not isinstance(self.std_floor, numbers.Real):
            raise TypeError(f"std_floor must be a real number, got {type(self.std_floor).__name__}")
        if not (np.isfinite(self.std_floor) and self.std_floor > 0):
            raise ValueError(f"std_floor must be finite and > 0, got {self.std_floor!r}")
        mean, std = mean.copy(), std.copy()
        mean.setflags(write=False)
        std.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "std", std)

    @property
    def scale(self) -> np.ndarray:
        """Divisor actually used, ``max(std, std_floor)``, shape (d,)."""
        return np.maximum(self.std, self.std_floor)

    @property
    def floored(self) -> np.ndarray:
        """Boolean mask (d,) of coordinates whose std was below the floor (reported, not hidden)."""
        return self.std < self.std_floor

    @classmethod
    def fit(cls, demonstrations, std_floor=STD_FLOOR):
        """Fit mean and std on the pooled states of all demonstrations.

        Parameters
        ----------
        demonstrations : list of array_like, each shape (T_p, d), or one (N, d) array
        std_floor : float, default STD_FLOOR = 1e-6

        Returns
        -------
        Standardizer

        Notes
        -----
        Statistics pool all expert states (not per expert) so every method sees one fixed
        coordinate system; the population std (ddof = 0) is used.

        Examples
        --------
        >>> s = Standardizer.fit([np.array([[0.0, 1.0], [2.0, 1.0]])])
        >>> print(bool(np.array_equal(s.mean, [1.0, 1.0]) and np.array_equal(s.floored, [False, True])))
        True
        """
        if isinstance(demonstrations, np.ndarray) and demonstrations.ndim == 2:
            demonstrations = [demonstrations]
        if isinstance(demonstrations, (list, tuple)) and len(demonstrations) > 0:
            d = _states(demonstrations[0], "demonstrations[0]").shape[1]
        else:
            d = None
        pool = np.concatenate(_expert_list(demonstrations, d, "demonstrations", "demonstrations[0]"), axis=0)
        return cls(pool.mean(axis=0), pool.std(axis=0), std_floor)

    def transform(self, states):
        r"""Standardise states, :math:`z = (s - m) / \max(\sigma, \sigma_{min})`.

        Parameters
        ----------
        states : array_like, shape (n, d) or (d,)

        Returns
        -------
        ndarray, same shape as ``states``

        Examples
        --------
        >>> s = Standardizer(np.array([1.0]), np.array([2.0]))
        >>> print(bool(np.allclose(s.transform([[3.0], [-1.0]]), [[1.0], [-1.0]])))
        True
        """
        s = _real_array(states, "states")
        d = self.mean.shape[0]
        if s.ndim not in (1, 2) or s.shape[-1] != d or s.size == 0:
            raise ValueError(f"states must have shape (n, {d}) or ({d},) with n >= 1, got shape {s.shape}")
        _check_finite(s, "states")
        return (s - self.mean) / self.scale

# =============================================================================
# Part 2: the paper's experiment (Sec. 3.3, Sec. 4, Table 1, Figure 3)
# =============================================================================
# Everything below composes the pieces above with `envs` (the dynamics) and
# `dqn_numpy` (the learner), imported at the top when they sit next to this file.



def _need_siblings():
    if envs is None or dqn_numpy is None:
        raise ImportError("the experiment half of smmotil.py needs envs.py and dqn_numpy.py "
                          f"next to it ({_MISSING_SIBLINGS})")


REPO_DIR = Path(__file__).resolve().parent
"""Folder of this file: every default path below hangs off it, never off the cwd."""
DATA_DIR = REPO_DIR / "data"
"""Cached expert demonstrations (committed)."""
RESULTS_DIR = REPO_DIR / "results"
"""Per-run result files (not committed; `summary.json` of the full run is copied to figures/)."""
FIGURES_DIR = REPO_DIR / "figures"
"""The committed PNGs of Figure 3 and the full run's summary."""

SETTINGS = {
    "pendulum-length": ("Pendulum", "length"),
    "pendulum-mass": ("Pendulum", "mass"),
    "cartpole-length": ("CartPole", "length"),
    "cartpole-mass": ("CartPole", "masscart"),
}
"""The four panels of Figure 3: setting -> (environment, parameter varied in Table 1)."""
METHODS = ("scotil", "smmotil")
"""The two imitation methods compared by the paper (Sec. 3.1 and 3.2)."""
CONTROLS = ("true_reward", "constant", "random")
"""Reference curves without which Figure 3 cannot be read (not in the paper)."""
RUN_KINDS = METHODS + CONTROLS


def _check_pendulum_version(version):
    if version not in ("v0", "v1"):
        raise ValueError(f"pendulum_version must be 'v0' or 'v1', got {version!r}")


@dataclasses.dataclass(frozen=True)
class ExpertConfig:
    """How the experts of Table 1 are trained and their demonstrations recorded."""

    episodes: int = 400
    """Training episodes per expert; the best greedy checkpoint is kept (paper: not given)."""
    seeds: tuple = (0, 1)
    """One DQN per seed is trained and the best by greedy evaluation kept (not in the paper)."""
    eval_episodes: int = 10
    """Greedy episodes that measure the expert's return (reported, not used to select)."""
    demo_seed: int = 2021
    """Reset seed of the one recorded demonstration (paper: one demonstration per expert)."""
    pendulum_version: str = "v0"
    """Pendulum dynamics; the paper used gym's Pendulum-v0 (see envs.Pendulum)."""

    def __post_init__(self):
        _positive_int(self.episodes, "episodes")
        _positive_int(self.eval_episodes, "eval_episodes")
        _positive_int(self.demo_seed, "demo_seed", minimum=0)
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise ValueError(f"seeds must be a non-empty tuple of integers, got {self.seeds!r}")
        for seed in self.seeds:
            _positive_int(seed, "seeds", minimum=0)
        _check_pendulum_version(self.pendulum_version)


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """Everything an imitation or control run depends on besides (setting, method, seed)."""

    episodes: int = 300
    """Training episodes per run (paper: not given; Figure 3's x axis)."""
    n_directions: int = 50
    """K, fresh directions drawn every episode (paper appendix: 50 projections)."""
    reward_alpha: float = REWARD_ALPHA
    """α of r = α·exp(−β·n·c): the reward of a state that matches exactly."""
    reward_beta: float = REWARD_BETA
    """β of r = α·exp(−β·n·c); n·c is a squared projected gap in standardised units."""
    smmotil_part: str = "agent"
    """Which SMMOTIL per-state cost becomes the reward: "agent" or "tuple" (see imitate)."""
    scotil_atoms: int = 200
    """Atoms of SCOTIL's subsampled expert measure (paper Sec. 3.1: t, the episode length)."""
    scotil_exact_pool: bool = False
    """Ablation: match the whole concatenated pool instead of a subsample (not the paper)."""
    constant_reward: float = 0.6
    """Per-step reward of the constant control: the measured mean imitation reward per step
    of the full run, 0.59-0.66 (`mean_imitation_reward_per_step` in figures/summary.json)."""
    moving_window: int = 10
    """Episodes in the moving average of the true return plotted in Figure 3."""
    final_window: int = 30
    """Last episodes whose mean true return is a run's final score."""
    pendulum_version: str = "v0"
    """Pendulum dynamics for the agent; the paper used gym's Pendulum-v0."""
    bootstrap_samples: int = 10000
    """Resamples of the bootstrap confidence interval of SMMOTIL − SCOTIL."""
    confidence: float = 0.95
    """Level of that interval."""
    dqn: object = None
    """A dqn_numpy.DQNConfig for the learner (None: its defaults); `seed` is set per run."""

    def __post_init__(self):
        for name in ("episodes", "n_directions", "scotil_atoms", "moving_window",
                     "final_window", "bootstrap_samples"):
            _positive_int(getattr(self, name), name)
        for name in ("reward_alpha", "reward_beta", "constant_reward"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
                raise TypeError(f"{name} must be a finite real number, got {value!r}")
        if self.reward_alpha <= 0 or self.reward_beta < 0:
            raise ValueError(f"reward_alpha must be > 0 and reward_beta >= 0, got "
                             f"{self.reward_alpha!r} and {self.reward_beta!r}")
        if self.smmotil_part not in ("agent", "tuple"):
            raise ValueError(f"smmotil_part must be 'agent' or 'tuple', got {self.smmotil_part!r}")
        _check_pendulum_version(self.pendulum_version)
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence!r}")
        if self.dqn is not None and (dqn_numpy is None or not isinstance(self.dqn, dqn_numpy.DQNConfig)):
            raise TypeError(f"dqn must be a dqn_numpy.DQNConfig or None, got {type(self.dqn).__name__}")

    def dqn_config(self, seed, **overrides):
        """The learner's config of one run: `dqn` (or the defaults) with `seed` set."""
        _need_siblings()
        base = dqn_numpy.DQNConfig() if self.dqn is None else self.dqn
        return dataclasses.replace(base, seed=seed, **overrides)


# ---------------------------------------------------------------------------
# Validation helpers for the runner's arguments
# ---------------------------------------------------------------------------
def _check_setting(setting):
    if setting not in SETTINGS:
        raise ValueError(f"setting must be one of {sorted(SETTINGS)}, got {setting!r}")
    return setting


def _check_kind(method, allowed=RUN_KINDS):
    if method not in allowed:
        raise ValueError(f"method must be one of {list(allowed)}, got {method!r}")
    return method


def _make_env(env_name, params, pendulum_version):
    """One environment of the experiment, with the paper's Pendulum-v0 ordering."""
    if env_name == "Pendulum":
        return envs.make(env_name, version=pendulum_version, **params)
    return envs.make(env_name, **params)


def expert_params(setting):
    """Constructor parameters of the five experts of one setting (Table 1, via envs)."""
    _need_siblings()
    return envs.expert_params(*SETTINGS[_check_setting(setting)])


# ---------------------------------------------------------------------------
# Experts (paper Sec. 4: "we gather diverse optimal expert demonstrations ... using a DQN")
# ---------------------------------------------------------------------------
def train_expert(env_name, params, config=None):
    """Train one expert DQN on its own dynamics and true reward; record its demonstration.

    Each of ``config.seeds`` trains a DQN that keeps the best greedy checkpoint found
    during training (dqn_numpy.train); the seed whose agent evaluates best is kept, so the
    expert is "as good as it can get" within that budget.  The demonstration is one greedy
    episode from ``reset(seed=config.demo_seed)``.

    Returns
    -------
    states : ndarray, shape (T, obs_dim)
        The demonstration.
    meta : dict
        Parameters, training seed, greedy evaluation mean return, demonstration return
        and length, training wall time.
    """
    config = ExpertConfig() if config is None else config
    _need_siblings()
    start = time.perf_counter()
    env = _make_env(env_name, params, config.pendulum_version)
    eval_env = _make_env(env_name, params, config.pendulum_version)
    best = None
    for seed in config.seeds:
        # each seed keeps its best greedy checkpoint; across seeds the best evaluation wins
        _, agent = dqn_numpy.train(env, dqn_numpy.DQNConfig(seed=seed), config.episodes,
                                   eval_env=eval_env)
        returns = dqn_numpy.evaluate(agent, eval_env, config.eval_episodes,
                                     seed=config.demo_seed + 1)
        if best is None or returns.mean() > best[2].mean():
            best = (seed, agent, returns)
    seed, agent, returns = best
    # the demonstration: the next observations s_1..s_T, the states an agent's reward sees
    states, demo_return = dqn_numpy.rollout(eval_env, agent.greedy_action, config.demo_seed)
    meta = {
        "env": env_name, "params": dict(params), "train_seed": seed,
        "seeds_tried": list(config.seeds),
        "train_episodes": config.episodes, "eval_return_mean": float(np.mean(returns)),
        "eval_return_std": float(np.std(returns)), "demo_seed": config.demo_seed,
        "demo_return": float(demo_return), "demo_length": int(len(states)),
        "seconds": time.perf_counter() - start,
    }
    return states, meta


@dataclasses.dataclass(frozen=True)
class ExpertSet:
    """The five demonstrations of one setting with their metadata."""

    setting: str
    """Key of SETTINGS."""
    states: tuple
    """Five arrays (T_p, obs_dim), in the order of Table 1."""
    meta: tuple
    """Five dicts as returned by `train_expert`."""

    def digest(self):
        """Short hash of the demonstrations: a result computed from other demos is stale."""
        h = hashlib.sha256()
        for s in self.states:
            h.update(np.ascontiguousarray(s).tobytes())
        return h.hexdigest()[:16]


def expert_file(setting, data_dir=DATA_DIR):
    """Path of the cached demonstrations of one setting."""
    return Path(data_dir) / f"experts_{setting}.npz"


def save_experts(expert_set, data_dir=DATA_DIR):
    """Write an ExpertSet as .npz (arrays `states_0..4` and a JSON string `meta`), atomically."""
    arrays = {f"states_{i}": s for i, s in enumerate(expert_set.states)}
    arrays["meta"] = np.array(json.dumps({"setting": expert_set.setting,
                                          "experts": list(expert_set.meta)}))
    _atomic_savez(expert_file(expert_set.setting, data_dir), arrays)


def load_experts(setting, data_dir=DATA_DIR):
    """Read and check the cached demonstrations of one setting.

    Raises
    ------
    FileNotFoundError
        When the file is absent.
    ValueError
        When its keys, shapes, dimension, values or parameters are not those of Table 1.
    """
    env_name, _ = SETTINGS[_check_setting(setting)]
    path = expert_file(setting, data_dir)
    params = list(expert_params(setting))
    want = {"meta"} | {f"states_{i}" for i in range(len(params))}
    obs_dim = envs.make(env_name).obs_dim
    with np.load(path, allow_pickle=False) as f:
        if set(f.files) != want:
            raise ValueError(f"demonstration file {path}: expected keys {sorted(want)}, "
                             f"got {sorted(f.files)}")
        meta = json.loads(str(f["meta"]))
        states = tuple(np.array(f[f"states_{i}"]) for i in range(len(params)))
    for i, s in enumerate(states):
        if s.ndim != 2 or s.shape[1] != obs_dim or s.shape[0] < 1:
            raise ValueError(f"demonstration file {path}: states_{i} must have shape "
                             f"(T >= 1, {obs_dim}), got {s.shape}")
        if s.dtype != np.float64 or not np.all(np.isfinite(s)):
            raise ValueError(f"demonstration file {path}: states_{i} must be finite float64, "
                             f"got dtype {s.dtype}")
    if meta.get("setting") != setting or [m.get("params") for m in meta.get("experts", [])] != params:
        raise ValueError(f"demonstration file {path}: metadata is for "
                         f"{meta.get('setting')!r} with parameters "
                         f"{[m.get('params') for m in meta.get('experts', [])]}, "
                         f"expected {setting!r} with {params}")
    return ExpertSet(setting, states, tuple(meta["experts"]))


def _expert_task(args):
    env_name, params, config = args
    return train_expert(env_name, params, config)


def ensure_experts(settings=tuple(SETTINGS), regenerate=False, executor=None,
                   data_dir=DATA_DIR, config=None, progress=print):
    """Load the cached demonstrations of `settings`, training the missing ones.

    Parameters
    ----------
    regenerate : bool
        Retrain every expert of `settings` even when a cache file exists.
    executor : concurrent.futures.Executor, optional
        Where the expert trainings run (default: a process pool over the cores).

    Returns
    -------
    dict setting -> ExpertSet
    """
    config = ExpertConfig() if config is None else config
    out, todo = {}, []
    for setting in settings:
        _check_setting(setting)
        if not regenerate and expert_file(setting, data_dir).exists():
            out[setting] = load_experts(setting, data_dir)
        else:
            todo.append(setting)
    if not todo:
        return out
    tasks = [(s, i, (SETTINGS[s][0], p, config))
             for s in todo for i, p in enumerate(expert_params(s))]
    results = {}
    with _executor_or_default(executor) as ex:
        for (s, i, _), (states, meta) in zip(tasks, ex.map(_expert_task, [t for *_, t in tasks])):
            results[s, i] = (states, meta)
            progress(f"expert {s} {meta['params']}: eval return {meta['eval_return_mean']:.1f}, "
                     f"demo length {meta['demo_length']}, {meta['seconds']:.1f}s")
    for s in todo:
        n = len(expert_params(s))
        expert_set = ExpertSet(s, tuple(results[s, i][0] for i in range(n)),
                               tuple(results[s, i][1] for i in range(n)))
        save_experts(expert_set, data_dir)
        out[s] = expert_set
    return out


# ---------------------------------------------------------------------------
# Imitation (paper Sec. 3.3): DQN on pseudo-rewards computed at the end of each episode
# ---------------------------------------------------------------------------
def imitation_reward_fn(method, expert_set, config, rng):
    """The `reward_fn` of dqn_numpy.train for SCOTIL or SMMOTIL.

    At the end of every episode the agent's states s_1..s_n are standardised with the
    experts' pooled statistics, K fresh directions are drawn from `rng` (unbiased Monte
    Carlo, math.md Sec. 5), the per-state costs c_t are computed and turned into rewards
    r_t = α·exp(−β·n·c_t).

    Cost units.  SCOTIL's c_t sums to SW2²(agent, expert measure).  SMMOTIL's costs are
    divided by λ_a(1 − λ_a) (λ_a = 1/(P+1), uniform weights): with ``part="agent"`` the
    result is exactly the per-state SW2² cost to the per-direction expert barycenter, in
    the same units as SCOTIL's (math.md Sec. 4), so the two methods differ only by their
    target, mixture vs barycenter.  ``part="tuple"`` (the ablation) adds the experts'
    spread at the agent state's rank, (1 − λ_a)V_r/(λ_a(1 − λ_a)), which sums to a
    constant over the episode but varies from state to state with the agent's ranks: it
    is noise in the per-state reward, hence ``"agent"`` is the default.

    SCOTIL draws its subsample once per run from `rng` (paper Sec. 3.1: one averaged
    demonstration); ``config.scotil_exact_pool`` matches the whole pool instead.
    """
    _check_kind(method, METHODS)
    scaler = Standardizer.fit(expert_set.states)
    experts = [scaler.transform(s) for s in expert_set.states]
    if method == "scotil":
        if config.scotil_exact_pool:
            target = np.concatenate(experts, axis=0)
        else:
            target = concatenate_and_subsample(experts, config.scotil_atoms, rng)
    else:
        lam_a = 1.0 / (len(experts) + 1)
        unit = 1.0 / (lam_a * (1.0 - lam_a))

    def reward_fn(next_observations):
        x = scaler.transform(next_observations)
        theta = sample_directions(config.n_directions, x.shape[1], rng)
        if method == "scotil":
            costs = sliced_w2_costs(x, target, theta)
        elif config.smmotil_part == "agent":
            costs = barycenter_w2_costs(x, experts, theta)  # = unit * part="agent" cost
        else:
            costs = unit * sliced_mw2_costs(x, experts, theta, part="tuple")
        return cost_to_reward(costs, len(x), alpha=config.reward_alpha, beta=config.reward_beta)

    return reward_fn


def _run_rng(seed, method):
    """The Generator of one run's own randomness: directions, SCOTIL's subsample, and the
    random policy's actions.

    Spawned from (seed, method) and never shared with the learner, whose streams come from
    `seed` alone (dqn_numpy.train): seed s of SCOTIL, SMMOTIL and the controls shares the
    network initialisation and exploration (common random numbers).
    """
    return np.random.default_rng(np.random.SeedSequence([seed, RUN_KINDS.index(method)]))


def imitate(method, setting, seed, config=None, expert_set=None):
    """Train an agent on the agent's dynamics from imitation rewards alone.

    The environment reward is never given to the learner: it is recorded in
    ``history["return"]`` for evaluation only.  No greedy checkpoint is selected
    (``keep_best`` and the periodic evaluation are switched off): Figure 3 plots the
    training curve, and the returned agent is the last one.

    Parameters
    ----------
    method : {"scotil", "smmotil"}
    setting : str, a key of SETTINGS
    seed : int >= 0
    config : ExperimentConfig, optional
    expert_set : ExpertSet, optional
        Default: the cached demonstrations of `setting` (see `ensure_experts`).

    Returns
    -------
    history : dict of ndarray
        As returned by dqn_numpy.train ("return", "imitation_return", "length", ...).
    agent : dqn_numpy.DQNAgent
    """
    _check_kind(method, METHODS)
    _check_setting(setting)
    seed = _positive_int(seed, "seed", minimum=0)
    config = ExperimentConfig() if config is None else config
    expert_set = load_experts(setting) if expert_set is None else expert_set
    env_name, _ = SETTINGS[setting]
    env = _make_env(env_name, envs.PAPER_EXPERTS[env_name]["agent"], config.pendulum_version)
    reward_fn = imitation_reward_fn(method, expert_set, config, _run_rng(seed, method))
    dqn_config = config.dqn_config(seed, keep_best=False, eval_every=0)
    return dqn_numpy.train(env, dqn_config, config.episodes, reward_fn=reward_fn)


def control(kind, env_name, seed, config=None):
    """One control run on the agent's dynamics.

    - ``"true_reward"``: the same DQN trained on the environment's reward (upper reference;
      its best greedy checkpoint is not used, the curve is its training return).
    - ``"constant"``: the same DQN given ``config.constant_reward`` on every step, a reward
      with no information about the experts.  On CartPole it is a survival bonus that
      alone solves the task; on Pendulum it carries no signal at all.
    - ``"random"``: uniformly random actions (lower reference).

    Returns
    -------
    history : dict of ndarray with at least "return" and "length".
    """
    _check_kind(kind, CONTROLS)
    _need_siblings()
    seed = _positive_int(seed, "seed", minimum=0)
    config = ExperimentConfig() if config is None else config
    if env_name not in envs.PAPER_EXPERTS:
        raise ValueError(f"env_name must be one of {sorted(envs.PAPER_EXPERTS)}, got {env_name!r}")
    env = _make_env(env_name, envs.PAPER_EXPERTS[env_name]["agent"], config.pendulum_version)
    if kind == "random":
        rng = _run_rng(seed, kind)
        episodes = [dqn_numpy.rollout(env, lambda obs: int(rng.integers(env.n_actions)),
                                      int(rng.integers(2**31))) for _ in range(config.episodes)]
        returns = np.array([total for _, total in episodes])
        lengths = np.array([len(states) for states, _ in episodes], dtype=np.int64)
        return {"return": returns, "length": lengths}
    reward_fn = None
    if kind == "constant":
        value = config.constant_reward

        def reward_fn(next_observations):
            return np.full(len(next_observations), value)
    dqn_config = config.dqn_config(seed, keep_best=False, eval_every=0)
    history, _ = dqn_numpy.train(env, dqn_config, config.episodes, reward_fn=reward_fn)
    return history


def run_single(group, method, seed, config, expert_set=None):
    """One run of the sweep: a pure function of its arguments.

    `group` is a setting for the imitation methods and an environment name for the
    controls (the controls live on the agent's dynamics, which both settings of an
    environment share, so they are run once per environment).
    """
    start = time.perf_counter()
    if method in METHODS:
        history, _ = imitate(method, group, seed, config, expert_set)
    else:
        history = control(method, group, seed, config)
    history = {k: np.asarray(v) for k, v in history.items()}
    history["seconds"] = np.array(time.perf_counter() - start)
    return history


# ---------------------------------------------------------------------------
# The sweep: independent runs on any Executor, saved atomically, resumable
# ---------------------------------------------------------------------------
RUN_INPUTS = {
    "scotil": ("n_directions", "reward_alpha", "reward_beta", "scotil_atoms", "scotil_exact_pool"),
    "smmotil": ("n_directions", "reward_alpha", "reward_beta", "smmotil_part"),
    "true_reward": (),
    "constant": ("constant_reward",),
    "random": (),
}
"""ExperimentConfig fields each run kind reads, besides episodes, pendulum_version and dqn.

A saved run is stale only when one of its own inputs changed: changing the constant
reward recomputes the constant control, not the imitation runs, and the summary's fields
(windows, bootstrap) recompute nothing."""


def config_digest(config, method=None):
    """Short hash of a config, or of only the fields that runs of `method` read.

    Names a result folder (method None: the whole config) and detects stale saved runs.
    """
    fields = dataclasses.asdict(config)
    if method is not None:
        keep = ("episodes", "pendulum_version", "dqn") + RUN_INPUTS[method]
        fields = {k: fields[k] for k in keep}
    text = json.dumps(fields, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _atomic_savez(path, arrays):
    """np.savez to a temporary file in the same folder, then rename: never half a file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def result_file(results_dir, group, method, seed):
    """Path of one run's result."""
    return Path(results_dir) / f"{group}__{method}__seed{seed:03d}.npz"


def _run_meta(group, method, seed, config, demo_digest):
    return {"group": group, "method": method, "seed": seed, "episodes": config.episodes,
            "config": config_digest(config, method), "demos": demo_digest}


def load_result(path, meta):
    """A saved run, or None when the file is missing, unreadable or for other inputs."""
    try:
        with np.load(path, allow_pickle=False) as f:
            saved = json.loads(str(f["meta"]))
            history = {k: np.array(f[k]) for k in f.files if k != "meta"}
    except Exception:  # a corrupt file is recomputed, not trusted
        return None
    if saved != meta or "return" not in history or history["return"].shape != (meta["episodes"],):
        return None
    return history


def _task(args):
    group, method, seed, config, expert_set = args
    return run_single(group, method, seed, config, expert_set)


def _executor_or_default(executor):
    """The caller's executor (left open), or a process pool over the cores (closed after)."""
    if executor is not None:
        return contextlib.nullcontext(executor)
    return concurrent.futures.ProcessPoolExecutor(max_workers=os.cpu_count())


def run_experiment(settings=tuple(SETTINGS), methods=RUN_KINDS, seeds=10, episodes=None,
                   executor=None, results_dir=RESULTS_DIR, figures_dir=None, config=None,
                   expert_sets=None, progress=print):
    """Run the reproduction of Figure 3 and summarise it.

    Every run is an independent pure function of (group, method, seed, config) and is
    submitted to `executor`; each finished run is saved atomically to `results_dir` as
    soon as it arrives, so an interrupted experiment resumes where it stopped.  A saved
    file whose metadata (episodes, config digest, demonstrations digest) does not match,
    or that cannot be read, is recomputed.

    Parameters
    ----------
    settings : sequence of keys of SETTINGS
    methods : sequence of "scotil", "smmotil", "true_reward", "constant", "random"
    seeds : int or sequence of int
        An int n means seeds 0..n−1.
    episodes : int, optional
        Overrides ``config.episodes``.
    executor : concurrent.futures.Executor, optional
        Any Executor (a Dask ``client.get_executor()``, loky, ...); default a process pool
        over the machine's cores.  It is not shut down when passed in.
    results_dir, figures_dir : path-like
        Where runs and ``summary.json`` go; where the PNGs and a copy of the summary go
        (default: results_dir).
    expert_sets : dict setting -> ExpertSet, optional
        Default: the cached demonstrations.
    progress : callable(str)
        Receives one line per finished run, with elapsed time and ETA.

    Returns
    -------
    summary : dict (also written to ``results_dir/summary.json``)

    Raises
    ------
    RuntimeError
        After every other run has finished and been saved, when some runs crashed; the
        message names each failed (group, method, seed).
    """
    settings = [_check_setting(s) for s in settings]
    methods = [_check_kind(m) for m in methods]
    if not settings or not methods:
        raise ValueError(f"settings and methods must not be empty, got {settings}, {methods}")
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        seeds = list(range(_positive_int(seeds, "seeds")))
    else:
        seeds = [_positive_int(s, "seeds", minimum=0) for s in seeds]
        if not seeds:
            raise ValueError("seeds must not be empty")
    config = ExperimentConfig() if config is None else config
    if episodes is not None:
        config = dataclasses.replace(config, episodes=_positive_int(episodes, "episodes"))
    results_dir = Path(results_dir)
    figures_dir = results_dir if figures_dir is None else Path(figures_dir)
    for folder in (results_dir, figures_dir):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = tempfile.NamedTemporaryFile(dir=folder, delete=True)
            probe.close()
        except OSError as err:
            raise ValueError(f"results_dir/figures_dir {folder} cannot be written: {err}") from None
    if expert_sets is None and any(m in METHODS for m in methods):
        expert_sets = ensure_experts(settings, progress=progress)
    missing = [s for s in settings if any(m in METHODS for m in methods) and s not in expert_sets]
    if missing:
        raise ValueError(f"expert_sets has no demonstrations for {missing}; "
                         f"it has {sorted(expert_sets)}")

    # the runs: imitation methods per setting, controls once per environment
    runs = []
    for m in methods:
        groups = settings if m in METHODS else sorted({SETTINGS[s][0] for s in settings})
        runs += [(g, m, s) for g in groups for s in seeds]
    results, todo = {}, []
    for g, m, s in runs:
        digest = expert_sets[g].digest() if m in METHODS else ""
        meta = _run_meta(g, m, s, config, digest)
        saved = load_result(result_file(results_dir, g, m, s), meta)
        if saved is None:
            todo.append((g, m, s, meta))
        else:
            results[g, m, s] = saved
    progress(f"{len(runs)} runs: {len(runs) - len(todo)} already saved, {len(todo)} to compute")

    failures, start, done = [], time.perf_counter(), 0
    with _executor_or_default(executor) as ex:
        futures = {ex.submit(_task, (g, m, s, config, expert_sets.get(g) if m in METHODS else None)):
                   (g, m, s, meta) for g, m, s, meta in todo}
        for fut in concurrent.futures.as_completed(futures):
            g, m, s, meta = futures[fut]
            done += 1
            elapsed = time.perf_counter() - start
            eta = elapsed / done * (len(todo) - done)
            try:
                history = fut.result()
            except Exception as err:  # one crash must not lose the others
                failures.append((g, m, s, repr(err)))
                progress(f"[{done}/{len(todo)}] FAILED {g} {m} seed={s}: {err!r}")
                continue
            _atomic_savez(result_file(results_dir, g, m, s),
                          {**history, "meta": np.array(json.dumps(meta))})
            results[g, m, s] = history
            final = float(np.mean(history["return"][-config.final_window:]))
            progress(f"[{done}/{len(todo)}] {g} {m} seed={s}: final return {final:.1f} "
                     f"({float(history['seconds']):.1f}s) elapsed {elapsed:.0f}s eta {eta:.0f}s")

    summary = summarize(results, settings, methods, seeds, config)
    summary["failures"] = [list(f) for f in failures]
    summary["computed_runs"] = len(todo)             # runs computed by this call, and
    summary["seconds"] = time.perf_counter() - start  # its wall time (resumed runs excluded)
    for folder in {results_dir, figures_dir}:
        (folder / "summary.json").write_text(json.dumps(summary, indent=1))
    plot_figure3(summary, figures_dir)
    if failures:
        raise RuntimeError("runs failed (group, method, seed, error): " + "; ".join(map(str, failures)))
    return summary


# ---------------------------------------------------------------------------
# Summary: curves, final scores, normalised scores, SMMOTIL − SCOTIL interval, verdict
# ---------------------------------------------------------------------------
def moving_average(x, window):
    """Trailing mean over `window` episodes (over the episodes so far for the first ones)."""
    window = _positive_int(window, "window")
    x = np.asarray(x, dtype=np.float64)
    c = np.concatenate(([0.0], np.cumsum(x)))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def bootstrap_difference(a, b, samples, confidence, rng):
    """Percentile bootstrap interval of mean(a) − mean(b), each group resampled on its own.

    Also returns Welch's t statistic and its Welch–Satterthwaite degrees of freedom (no
    p-value: that would need the Student-t CDF, which numpy does not provide).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    ia = rng.integers(len(a), size=(samples, len(a)))
    ib = rng.integers(len(b), size=(samples, len(b)))
    diffs = a[ia].mean(axis=1) - b[ib].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(diffs, [tail, 1.0 - tail])
    va, vb = (a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)) if min(len(a), len(b)) > 1 else (np.nan, np.nan)
    t = (a.mean() - b.mean()) / np.sqrt(va + vb) if va + vb > 0 else np.nan
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if va + vb > 0 else np.nan
    return {"difference": float(a.mean() - b.mean()), "ci_low": float(lo), "ci_high": float(hi),
            "welch_t": float(t), "welch_df": float(df)}


SCORES = {
    "final": "mean true return of the last `final_window` episodes (where the run ends up)",
    "whole_run": "mean true return over all episodes (the paper's 'constantly higher "
                 "through the episodes': learning speed counts)",
}
"""The two per-seed scores of a run that the summary compares."""


def _claim_verdict(test):
    if test["ci_low"] > 0:
        return "SMMOTIL above SCOTIL (paper's claim holds)"
    if test["ci_high"] < 0:
        return "SCOTIL above SMMOTIL (paper's claim reversed)"
    return "no significant difference (claim not supported)"


def summarize(results, settings, methods, seeds, config):
    """Per setting and run kind: moving-average curves (mean, std over seeds), the two
    scores of SCORES (mean, population std over seeds, per seed), the normalised final
    score (random = 0, true-reward DQN = 1), and for each score the bootstrap interval of
    SMMOTIL − SCOTIL with the verdict on the paper's claim."""
    rng = np.random.default_rng(np.random.SeedSequence([len(seeds), config.bootstrap_samples]))
    out = {"config": dataclasses.asdict(config), "seeds": list(seeds), "scores": SCORES,
           "settings": {}}
    for setting in settings:
        env_name = SETTINGS[setting][0]
        entry = {"env": env_name, "methods": {}}
        per_seed = {}
        for m in methods:
            g = setting if m in METHODS else env_name
            runs = [results[g, m, s] for s in seeds if (g, m, s) in results]
            if not runs:
                continue
            curves = np.array([moving_average(r["return"], config.moving_window) for r in runs])
            per_seed[m] = {"final": np.array([np.mean(r["return"][-config.final_window:]) for r in runs]),
                           "whole_run": np.array([np.mean(r["return"]) for r in runs])}
            stats = {"n_seeds": len(runs), "curve_mean": curves.mean(axis=0).tolist(),
                     "curve_std": curves.std(axis=0).tolist()}
            for kind, x in per_seed[m].items():
                stats.update({f"{kind}_mean": float(x.mean()), f"{kind}_std": float(x.std()),
                              f"{kind}_per_seed": x.tolist()})
            stats["mean_imitation_reward_per_step"] = (
                float(np.sum([np.nansum(r["imitation_return"]) for r in runs])
                      / np.sum([np.sum(r["length"]) for r in runs])) if m in METHODS else None)
            entry["methods"][m] = stats
        if "random" in per_seed and "true_reward" in per_seed:
            lo, hi = per_seed["random"]["final"].mean(), per_seed["true_reward"]["final"].mean()
            for m, x in per_seed.items():
                entry["methods"][m]["normalised_score"] = float((x["final"].mean() - lo) / (hi - lo))
        if "scotil" in per_seed and "smmotil" in per_seed:
            for kind in SCORES:
                test = bootstrap_difference(per_seed["smmotil"][kind], per_seed["scotil"][kind],
                                            config.bootstrap_samples, config.confidence, rng)
                test["verdict"] = _claim_verdict(test)
                entry["smmotil_minus_scotil" + ("" if kind == "final" else f"_{kind}")] = test
        out["settings"][setting] = entry
    return out


STYLE = {"smmotil": ("SMMOTIL", "C0"), "scotil": ("SCOTIL", "C1"),
         "true_reward": ("DQN on true reward", "k"), "constant": ("constant reward", "C2"),
         "random": ("random policy", "C7")}
"""Label and colour of each run kind in Figure 3."""


def plot_figure3(summary, figures_dir=None):
    """The four panels of Figure 3: mean ± std over seeds of the moving true return.

    Writes ``figure3_<setting>.png`` per setting and ``figure3.png`` (all panels) to
    `figures_dir` when given; returns the matplotlib Figure of all panels.
    """
    from matplotlib.figure import Figure  # imported here: the OT half needs numpy only

    def draw(ax, setting, entry):
        for m, stats in entry["methods"].items():
            label, colour = STYLE[m]
            mean, std = np.array(stats["curve_mean"]), np.array(stats["curve_std"])
            x = np.arange(1, len(mean) + 1)
            ax.plot(x, mean, color=colour, label=label, lw=1.5)
            ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2, lw=0)
        ax.set_title(setting)
        ax.set_xlabel("episode")
        ax.set_ylabel(f"true return, moving mean ({summary['config']['moving_window']} ep.)")

    items = list(summary["settings"].items())
    cols = min(2, len(items))
    rows = -(-len(items) // cols)
    fig = Figure(figsize=(6 * cols, 4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, (setting, entry) in zip(axes, items):
        draw(ax, setting, entry)
        if figures_dir is not None:
            single = Figure(figsize=(6, 4), layout="constrained")
            ax1 = single.subplots()
            draw(ax1, setting, entry)
            ax1.legend(fontsize=8)
            single.savefig(Path(figures_dir) / f"figure3_{setting}.png", dpi=90)
    for ax in axes[len(items):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8)
    if figures_dir is not None:
        fig.savefig(Path(figures_dir) / "figure3.png", dpi=90)
    return fig


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------
QUICK = {"seeds": 3, "episodes": 100}
"""`--quick`: the reduced sweep for a first look and for CI."""


def main(argv=None):
    """`python smmotil.py [--quick] ...`: reproduce Figure 3 (see --help)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="smmotil.py", description="Reproduce Figure 3 of Sebag, Cohen & Deisenroth (2021): "
        "SCOTIL vs SMMOTIL imitation of the Table 1 experts, with controls.")
    parser.add_argument("--quick", action="store_true",
                        help=f"reduced sweep ({QUICK['seeds']} seeds, {QUICK['episodes']} episodes) "
                        "into results/quick; the committed figures are not touched")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 10)")
    parser.add_argument("--episodes", type=int, default=None,
                        help=f"episodes per run (default {ExperimentConfig.episodes})")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS),
                        help="panels to run (default: all four)")
    parser.add_argument("--methods", nargs="+", default=list(RUN_KINDS), choices=list(RUN_KINDS),
                        help="methods and controls to run (default: all)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(),
                        help="processes of the default pool (default: the machine's cores)")
    parser.add_argument("--results-dir", type=Path, default=None,
                        help="where runs and summary.json go (default results/full or results/quick)")
    parser.add_argument("--figures-dir", type=Path, default=None,
                        help="where the PNGs go (default figures/ for the full run, "
                        "the results dir for --quick)")
    parser.add_argument("--regenerate-experts", action="store_true",
                        help="retrain the 20 experts and overwrite data/experts_*.npz")
    parser.add_argument("--experts-only", action="store_true",
                        help="stop after loading (or, with --regenerate-experts, retraining) "
                        "the experts; prints their table")
    args = parser.parse_args(argv)
    try:
        return _run_cli(args)
    except (ValueError, TypeError) as err:  # bad option values: a usage error, not a traceback
        parser.error(str(err))


def _run_cli(args):
    """The body of `main` once the options are parsed."""
    seeds = args.seeds if args.seeds is not None else (QUICK["seeds"] if args.quick else 10)
    episodes = args.episodes if args.episodes is not None else (
        QUICK["episodes"] if args.quick else ExperimentConfig.episodes)
    results_dir = args.results_dir or RESULTS_DIR / ("quick" if args.quick else "full")
    figures_dir = args.figures_dir or (results_dir if args.quick else FIGURES_DIR)
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(max_workers=_positive_int(args.workers, "workers")) as ex:
        expert_sets = None
        if args.experts_only or any(m in METHODS for m in args.methods):
            expert_sets = ensure_experts(args.settings, regenerate=args.regenerate_experts, executor=ex)
        if args.experts_only:
            print(format_experts(expert_sets))
            print(f"done in {time.perf_counter() - start:.0f}s")
            return 0
        try:
            summary = run_experiment(args.settings, args.methods, seeds, episodes, executor=ex,
                                     results_dir=results_dir, figures_dir=figures_dir,
                                     expert_sets=expert_sets)
        except RuntimeError as err:
            print(err, file=sys.stderr)
            return 1
    print(format_verdict(summary))
    print(f"done in {time.perf_counter() - start:.0f}s; summary: {results_dir / 'summary.json'}; "
          f"figures: {figures_dir}")
    return 0


def format_experts(expert_sets):
    """The table of the experts (Table 1 with what was measured) as plain text."""
    lines = [f"{'setting':16s} {'parameters':34s} {'eval return':>11s} {'demo return':>11s} "
             f"{'demo length':>11s} {'train s':>8s}"]
    for setting, expert_set in expert_sets.items():
        for m in expert_set.meta:
            lines.append(f"{setting:16s} {str(m['params']):34s} {m['eval_return_mean']:11.1f} "
                         f"{m['demo_return']:11.1f} {m['demo_length']:11d} {m['seconds']:8.1f}")
    return "\n".join(lines)


def format_verdict(summary):
    """The verdict table (paper claim vs this run) as plain text."""
    lines = [f"{'setting':17s} {'run':12s} {'final mean':>10s} {'std':>7s} {'norm.':>6s} "
             f"{'whole-run mean':>14s} {'std':>7s}"]
    for setting, entry in summary["settings"].items():
        for m, s in entry["methods"].items():
            norm = s.get("normalised_score")
            lines.append(f"{setting:17s} {m:12s} {s['final_mean']:10.1f} {s['final_std']:7.1f} "
                         f"{'' if norm is None else f'{norm:6.2f}':>6s} "
                         f"{s['whole_run_mean']:14.1f} {s['whole_run_std']:7.1f}")
        for key, label in (("smmotil_minus_scotil", "final"),
                           ("smmotil_minus_scotil_whole_run", "whole run")):
            t = entry.get(key)
            if t:
                lines.append(f"{setting:17s} SMMOTIL−SCOTIL, {label}: {t['difference']:+.1f} "
                             f"[{t['ci_low']:+.1f}, {t['ci_high']:+.1f}] -> {t['verdict']}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
