"""Sliced (multi-marginal) optimal-transport imitation rewards, SCOTIL and SMMOTIL, in NumPy.

Reference implementation of [1], Sec. 2.1-3.2, with the equations corrected as listed in
``notes/math.md`` (each function's docstring names the erratum it fixes).

Paper map (equation / section -> function)
    Eq. (2)  1D W2^2 of sorted atoms       -> w2_1d_costs (per-atom, any sizes and weights)
    Eq. (1)  sliced W2^2, Monte Carlo      -> sample_directions, sliced_w2_squared
    Eq. (5)  SCOTIL per-state cost         -> sliced_w2_costs
    Sec. 3.1 concatenate-and-subsample     -> concatenate_and_subsample
    Eq. (3)  1D multi-marginal MW^2        -> barycentric_cost, multimarginal_cost
    Eq. (4)  sliced multi-marginal SMW^2   -> sliced_mw2_squared
    Eq. (6)  SMMOTIL per-state cost        -> sliced_mw2_costs, barycenter_w2_costs
    Sec. 3.3 cost -> RL reward, states     -> cost_to_reward, Standardizer
    ---- imitation half (appended by the lead) -------------------------------------------
    Sec. 3.3, Sec. 4 imitation loop        -> imitate, run_experiment, main  (below)

Notation
    θ (theta)  (K, d) unit directions θ_k on S^{d-1}
    K          number of slices (paper: 50)
    T / n      atoms of a trajectory: expert T_p, agent n (paper: T = 200; n < T when
               a CartPole episode terminates early); each atom has mass 1/T_p or 1/n
    P          number of experts (paper: 5); d the state dimension
    λ (lam)    weights λ_0..λ_P of the P+1 measures, agent first (λ_a = λ_0), on the simplex

Run the checks: ``python -m pytest -q test_smmotil.py`` and
``python -m pytest -q --doctest-modules smmotil.py``.

References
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

import dataclasses
import functools
import numbers
import operator

import numpy as np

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
    cost dominated SMMOTIL's time beside the sorts; see _bench_ot.py).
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
