"""Sliced (multi-marginal) optimal-transport imitation rewards of SCOTIL and SMMOTIL [1], in NumPy.

Paper map, in file order (equation -> function)
    Eq. (1)   directions, Monte Carlo SW2²         sample_directions, sliced_w2_squared
    Eq. (2)   1D W2² per atom, any sizes/weights   w2_1d_costs
    Eq. (5)   SCOTIL per-state cost                sliced_w2_costs
    Sec. 3.1  concatenate and subsample            concatenate_and_subsample (λ_p ∝ T_p or 1/P)
    Eq. (3)   1D multi-marginal MW²                barycentric_cost, mw2_1d_costs, multimarginal_cost
    Eq. (4)   sliced multi-marginal SMW²           sliced_mw2_squared
    Eq. (6)   SMMOTIL per-state cost               sliced_mw2_costs, length_weights (λ_p ∝ T_p)
    Sec. 3.2  barycenter identity                  barycenter_w2_costs
    Sec. 3.3  cost -> reward, states, reward_fn    cost_to_reward, Standardizer, imitation_reward_fn
Notation: θ (K, d) unit directions (K slices, paper 50); agent states s_1..s_n; expert p has T_p states
(paper T = 200, P = 5), each of mass 1/T_p; measures μ^a (agent), μ_1..μ_P weighed by λ_0..λ_P on the
simplex, agent first (λ_a = λ_0); θ_k#μ is μ projected on θ_k; u^k_t = <s_t, θ_k> a projected state;
x_(r) the r-th smallest value of a sample. Any real dtype is computed in float64; a list of trajectories
may be one (P, T, d) array; ``rng`` takes what ``np.random.default_rng`` takes. Numpy only: copy it with
test_smmotil.py and run ``python -m pytest --doctest-modules test_smmotil.py smmotil.py``.
References (numbered as in the README)
    [1] I. Sebag, S. Cohen, M. P. Deisenroth. On Combining Expert Demonstrations ... arXiv:2307.10810.
    [2] S. Cohen et al. Sliced multi-marginal optimal transport. NeurIPS 2021 (arXiv:2102.07115).
    [3] R. Dadashi, L. Hussenot, M. Geist, O. Pietquin. Primal Wasserstein imitation learning. ICLR 2021.
    [4] S. Kolouri, P. Pope, C. Martin, G. Rohde. Sliced Wasserstein auto-encoders. ICLR 2019.
    [5] N. Bonneel, J. Rabin, G. Peyré, H. Pfister. Sliced and Radon Wasserstein barycenters. JMIV 2015.
    [6] R. Flamary et al. POT: Python Optimal Transport. JMLR 22(78):1-8, 2021.
"""

import dataclasses
import functools
import numbers
import warnings

import numpy as np

REWARD_ALPHA = 1.0
"""α of r = α·exp(−β·n·c): the reward of a perfectly matched state."""
REWARD_BETA = 1.0
"""β of r = α·exp(−β·n·c); n·c is a squared projected gap in standardised units."""
STD_FLOOR = 1e-6
"""Smallest std Standardizer divides by; a coordinate at the floor is constant over all experts."""
MAX_ABS = 1e150
"""Largest accepted |value| (states: max |entry|·√d), so squared projected gaps stay finite."""
PAPER_WEIGHTS = {"scotil": "length", "smmotil": "equal"}
"""Each method's expert weights in the paper: concatenating weighs by length, Eq. (6) gives each 1/P."""
_CHUNK = 2**20
"""Values per chunk of directions (directions × measures × atoms): bounds the memory used."""


# ---- Eq. (1), (2), (5): sliced W2 and the SCOTIL cost -----------------------------------
def sample_directions(K, d, rng):
    """K directions i.i.d. uniform on the sphere S^(d−1), as (K, d) unit rows: the nodes of Eq. (1), (4).

    θ_k = g_k/‖g_k‖, g_k ~ N(0, I_d), is uniform by rotation invariance [4, 5]; fresh per call: unbiased.
    Parameters
    ----------
    K, d, rng : ints >= 1, the slices (paper: 50) and state dimension; a seed (repeats its draws) or a Generator.
    Examples
    --------
    >>> theta = sample_directions(20000, 3, np.random.default_rng(0))
    >>> print(bool(np.allclose(theta.T @ theta / 20000, np.eye(3) / 3, atol=0.01)))  # E θθᵀ = I/d
    True
    """
    K, d = _check_int("K", K, 1), _check_int("d", d, 1)
    try:
        g = _generator(rng).standard_normal((K, d))  # (K, d)
        return g / np.linalg.norm(g, axis=1, keepdims=True)
    except MemoryError:
        raise MemoryError(f"K={K} directions of d={d} need {16 * K * d:.3g} bytes (two float64 "
                          f"(K, d) arrays) and do not fit in memory: choose a smaller K") from None


def w2_1d_costs(x, y, x_weights=None, y_weights=None):
    """Per-atom share of the squared 2-Wasserstein distance between two 1D measures, batched.

    For μ = Σ_i a_i δ(x_i), ν = Σ_j b_j δ(y_j) and A_i, B_j the cumulative weights of the sorted atoms, the
    monotone (north-west-corner) plan π_(i)(j) = max(0, min(A_i, B_j) − max(A_{i−1}, B_{j−1})) is optimal (in
    1D sorting is optimal for every convex cost of x − y), and atom x_i gets c_i = Σ_j π_ij (x_i − y_j)², in
    x's shape: Σ_i c_i = W2²(μ, ν) (POT's ``ot.emd2_1d`` [6]). Paper Eq. (2): equal sizes, uniform weights.
    Parameters
    ----------
    x, y : array_like, shapes (n,) and (m,), or (K, n) and (K, m); row k is one problem.
    x_weights, y_weights : array_like, shapes (n,) and (m,), optional; uniform if both None.
    Examples
    --------
    >>> rng = np.random.default_rng(0); x, y = rng.normal(size=7), rng.normal(size=4)
    >>> q = (np.arange(28) + 0.5) / 28               # W2² = ∫ (F⁻¹(q) − G⁻¹(q))² dq, on 1/28 cells
    >>> ref = np.mean((np.sort(x)[(q * 7).astype(int)] - np.sort(y)[(q * 4).astype(int)]) ** 2)
    >>> print(bool(np.isclose(w2_1d_costs(x, y).sum(), ref)))
    True
    """
    x, y, a, b = _check_w2_1d(x, y, x_weights, y_weights)
    X, Y = np.atleast_2d(x), np.atleast_2d(y)  # (K, n), (K, m)
    ox, oy = np.argsort(X, axis=1), np.argsort(Y, axis=1)  # rank -> atom
    if a is None:  # uniform weights: one coupling for all rows, from the sizes alone
        masses, (i, j) = _uniform_segments((X.shape[1], Y.shape[1]))  # (1, L) each
    else:  # one coupling per row, from the cumulative weights of the sorted atoms
        masses, (i, j) = _segments([np.cumsum(a[ox], axis=1), np.cumsum(b[oy], axis=1)])  # (K, L) each
    atom = np.take_along_axis(ox, i, 1)  # (K, L): segment l moves mass from x's atom of rank i_l
    y_l = np.take_along_axis(np.take_along_axis(Y, oy, 1), j, 1)  # (K, L): to y's value of rank j_l
    costs = _to_atoms(masses * (np.take_along_axis(X, atom, 1) - y_l) ** 2, atom, X.shape[1])
    return costs.reshape(np.shape(x))


def _segments(cums):
    """Comonotone coupling of M sorted 1D measures from their cumulative weights, each (R, n_p).

    The merged breakpoints q cut (0, 1] into segments (q_{l-1}, q_l] of mass q_l − q_{l−1}; segment l
    couples, in each measure p, its atom at quantile level q_l: the first sorted atom with cumulative
    weight >= q_l (POT's ``quantile_function``). Returns masses (R, L) and M ranks (R, L)."""
    q = np.sort(np.concatenate(cums, axis=1), axis=1)  # (R, N) merged breakpoints
    masses = np.diff(q, axis=1, prepend=0.0)  # (R, N)
    keep = np.any(masses > 0, axis=0)  # tied breakpoints leave empty segments
    ranks = []
    for c in cums:
        rank = np.array([np.searchsorted(c[r], q[r, keep]) for r in range(len(q))])  # (R, L)
        ranks.append(np.minimum(rank, c.shape[1] - 1))  # min: a rounding tail goes to the last atom
    return masses[:, keep], ranks


@functools.lru_cache(maxsize=16)  # speed: depends on sizes only; reused by every chunk of directions
def _uniform_segments(sizes):
    """_segments of uniform measures, (1, L) and M (1, L); breakpoints i/n_p are exact: equal ones merge."""
    masses, ranks = _segments([(np.arange(1, n + 1) / n)[None] for n in sizes])
    for arr in [masses, *ranks]:  # cached: the same arrays for every caller
        arr.setflags(write=False)
    return masses, ranks


def _to_atoms(seg, atoms, n):
    """Per-atom costs (K, n): the cost of each segment, seg (K, L), added to its atom (K, L)."""
    flat = (atoms + n * np.arange(len(seg))[:, None]).ravel()  # atom i of row k -> k·n + i
    return np.bincount(flat, weights=seg.ravel(), minlength=len(seg) * n).reshape(len(seg), n)


def _direction_blocks(theta, clouds):
    """θ (K, d) in row blocks whose projections of all `clouds` hold ≤ ~_CHUNK values (paper: one block)."""
    step = max(1, _CHUNK // (len(clouds) * sum(len(c) for c in clouds)))  # directions per block
    return [theta[k:k + step] for k in range(0, len(theta), step)]


def sliced_w2_squared(agent, expert, theta):
    """Monte Carlo squared sliced 2-Wasserstein distance SW2² (a float, no square root).

    SW2²(μ, ν) ≈ (1/K) Σ_k W2²(θ_k#μ, θ_k#ν), paper Eq. (1), each W2² the sum of w2_1d_costs. POT's
    ``ot.sliced_wasserstein_distance(X, Y, projections=theta.T, p=2)`` is its square root [6].
    Parameters
    ----------
    agent, expert, theta : array_like, shapes (n, d), (m, d) and (K, d) (unit rows).
    Examples
    --------
    >>> rng = np.random.default_rng(1); X = rng.normal(size=(25, 2)); theta = sample_directions(10, 2, rng)
    >>> sw2 = sliced_w2_squared(X, X + [3.0, 0.0], theta)   # a translation b: mean of <b, θ_k>²
    >>> print(bool(np.isclose(sw2, 9.0 * np.mean(theta[:, 0] ** 2))))
    True
    """
    agent, expert, theta = _check_sliced(agent, expert, theta)
    total = 0.0
    for block in _direction_blocks(theta, [agent, expert]):              # θ_k, (k, d) at a time
        w2 = w2_1d_costs(block @ agent.T, block @ expert.T).sum(axis=1)  # (k,) W2²(θ_k#μ, θ_k#ν)
        total += w2.sum()
    return float(total / len(theta))                                     # (1/K) Σ_k


def sliced_w2_costs(agent, expert, theta):
    """SCOTIL per-state cost: each agent state's share of the Monte Carlo SW2².

    c_t = (1/K) Σ_k c^k_t, c^k_t the w2_1d_costs of u^k_t against the projected expert atoms v^k
    (n = m: (u^k_t − v^k_(ρ))²/n, ρ the rank of u^k_t), so Σ_t c_t = sliced_w2_squared(agent, ...).
    Paper Eq. (5), corrected: the gap is squared (the paper's |·| sums to SW1, not SW2²); each term carries
    the atom mass 1/n (else the sum is n·SW2²); the matched expert index depends on k: η_{k,t}, not η_{p,t}.
    Parameters
    ----------
    agent, theta : array_like, shapes (n, d) (states in time order) and (K, d) (unit rows).
    expert : array_like, shape (m, d), any m (e.g. from concatenate_and_subsample).
    Returns costs (n,), in the agent's time order; costs, not rewards (see cost_to_reward).
    Examples
    --------
    >>> rng = np.random.default_rng(0); expert = rng.normal(size=(30, 3)); theta = sample_directions(20, 3, rng)
    >>> c = sliced_w2_costs(expert + [1.0, 2.0, 0.0], expert, theta)   # translation by b
    >>> print(bool(np.allclose(c, np.mean((theta @ [1.0, 2.0, 0.0]) ** 2) / 30)))  # <b, θ>²/n each
    True
    """
    agent, expert, theta = _check_sliced(agent, expert, theta)
    costs = np.zeros(len(agent))                                         # (n,)
    for block in _direction_blocks(theta, [agent, expert]):              # θ_k, (k, d) at a time
        costs += w2_1d_costs(block @ agent.T, block @ expert.T).sum(axis=0)  # Σ_k c^k_t
    return costs / len(theta)                                            # (1/K) Σ_k


def concatenate_and_subsample(demonstrations, n_atoms, rng, replace=False, expert_weights="length"):
    """SCOTIL's expert measure (paper Sec. 3.1): pool the P trajectories, draw ``n_atoms`` rows.

    Rows drawn uniformly (without replacement by default) are one averaged demonstration, with more variance
    and an upward bias than the whole pool (the exact-pool ablation); each of the Σ_q T_q states is as likely,
    so expert p weighs T_p/Σ_q T_q (by length). ``"equal"``: λ_p = 1/P, i.i.d. draws from (1/P) Σ_p μ_p (a state
    of p has probability 1/(P·T_p)), with replacement, since without it an expert of T_p < n_atoms/P states
    could not fill its share. With equal lengths the two coincide in law if ``replace`` (not in draws).
    Parameters
    ----------
    demonstrations : list of array_like, each of shape (T_p, d).
    n_atoms : int, atoms to draw (paper: T = 200); at most the pool size unless ``replace``.
    rng, replace, expert_weights : seed or Generator; bool, default False; {"length", "equal"} (needs replace).
    Returns the (n_atoms, d) pooled states in the order drawn.
    Examples
    --------
    >>> demos = [np.arange(6.0).reshape(3, 2), 10 + np.arange(8.0).reshape(4, 2)]
    >>> s = concatenate_and_subsample(demos, 7, np.random.default_rng(0))
    >>> print(bool(np.array_equal(np.sort(s, axis=0), np.sort(np.concatenate(demos), axis=0))))
    True
    >>> s = concatenate_and_subsample([np.zeros((2, 1)), np.ones((98, 1))], 10**5, 0, True, "equal")
    >>> print(bool(abs(s.mean() - 0.5) < 0.01))   # 2 states against 98: each expert 1/2
    True
    """
    clouds = _clouds(demonstrations, "demonstrations")
    pool = np.concatenate(clouds)  # (Σ_p T_p, d)
    n_atoms = _check_int("n_atoms", n_atoms, 1)
    rng = _generator(rng)
    replace = _check_bool("replace", replace)
    _check_choice("expert_weights", expert_weights, ("length", "equal"))
    if expert_weights == "equal" and not replace:
        raise ValueError("replace must be True for expert_weights='equal' (i.i.d. draws of λ_p = 1/P), got False")
    if not replace and n_atoms > len(pool):
        raise ValueError(f"n_atoms must be <= the pooled number of states {len(pool)} when "
                         f"replace=False, got {n_atoms}: draw fewer, or pass replace=True")
    p = None if expert_weights == "length" else np.concatenate(  # (Σ_p T_p,) mass 1/(P·T_p) of each state
        [np.full(len(c), 1 / (len(clouds) * len(c))) for c in clouds])
    return pool[rng.choice(len(pool), size=n_atoms, replace=replace, p=p)]


# ---- Eq. (3), (4), (6): multi-marginal W2 and the SMMOTIL cost ---------------------------
def barycentric_cost(points, weights):
    """Barycentric multi-marginal cost of tuples, c = Σ_j λ_j (x_j − x̄)²: the integrand of paper Eq. (3).

    With x̄ = Σ_i λ_i x_i, c = ½ Σ_{i,j} λ_i λ_j (x_i − x_j)², a sum of convex functions of differences: in
    1D the comonotone coupling is optimal [2]. Eq. (3), corrected: λ_j, not λ_t (a typo), weighs measure j.
    The agent factor κ. With the agent first (λ_a = λ_0 < 1) and the experts' barycenter
    b = Σ_{p≥1} λ_p x_p/(1 − λ_a), c = κ (x_0 − b)² + Σ_{p≥1} λ_p (x_p − b)², κ = λ_a(1 − λ_a) (5/36 for
    P = 5, uniform λ): only the first term depends on the agent; κ scales it against SCOTIL's W2².
    Parameters
    ----------
    points, weights : array_like (..., M), one value per measure on the last axis; λ (M,). Returns c >= 0, (...).
    Examples
    --------
    >>> x, lam = np.array([0.0, 1.0, 3.0]), np.array([0.2, 0.3, 0.5])
    >>> pair = 0.5 * np.sum(lam[:, None] * lam[None, :] * (x[:, None] - x[None, :]) ** 2)
    >>> print(bool(np.isclose(barycentric_cost(x, lam), pair)))
    True
    """
    x = _array(points, "points", "(..., M)", range(1, 65))  # numpy allows up to 64 axes
    return _barycentric([x[..., j] for j in range(x.shape[-1])], _simplex(weights, x.shape[-1], "weights"))


def _barycentric(xs, lam):
    """barycentric_cost of the tuples (xs[0], ..., xs[M-1]): M arrays of one shape, λ (M,)."""
    mean = sum(w * x for w, x in zip(lam, xs))  # x̄ = Σ_i λ_i x_i
    return sum(w * (x - mean) ** 2 for w, x in zip(lam, xs))  # Σ_j λ_j (x_j − x̄)²


def mw2_1d_costs(measures, weights=None, part="tuple"):
    """Per-atom share of measure 0 in the 1D multi-marginal MW², batched over rows.

    Uniform 1D measures μ_0..μ_P (any sizes n_p) are coupled comonotonically: the merged breakpoints
    i/n_p cut (0, 1] into segments l of mass w_l, each coupling the atoms x_{p,l} at that quantile
    level (equal sizes T: rank l, mass 1/T). Atom i of measure 0 gets, ``part="tuple"``,
    c_i = Σ_{l∋i} w_l c(x_{0,l}, ..., x_{P,l}) (c the barycentric_cost), so Σ_i c_i = MW²;
    ``part="agent"``, the agent's term Σ_{l∋i} w_l κ (x_{0,l} − b_l)² (κ the agent factor).
    Parameters
    ----------
    measures : list of M >= 2 array_like, each (n_p,) or (K, n_p); row k is one problem.
    weights, part : array_like (M,), λ on the simplex, uniform if None; {"tuple", "agent"} (λ_0 < 1).
    Returns costs in the shape of ``measures[0]``, in its given order.
    Examples
    --------
    >>> rng = np.random.default_rng(0); experts = [rng.normal(size=5), rng.normal(size=3)]
    >>> rest = [mw2_1d_costs([a, *experts]).sum() - mw2_1d_costs([a, *experts], part="agent").sum()
    ...         for a in (rng.normal(size=4), rng.normal(3.0, 2.0, size=4))]
    >>> print(bool(np.isclose(rest[0], rest[1])))   # the remainder does not depend on the agent
    True
    """
    vals, lam = _check_measures(measures, weights, part)
    first, *rest = [np.atleast_2d(v) for v in vals]                     # (K, n_0), P arrays (K, n_p)
    # sizes alone fix the coupling, one for all rows: segment l, mass w_l, couples ranks r_p(l) of every p
    masses, ranks = _uniform_segments((first.shape[1], *(x.shape[1] for x in rest)))
    ranks = [r[0] for r in ranks]                                       # M arrays (L,)
    atom = np.argsort(first, axis=1)[:, ranks[0]]                       # (K, L) measure 0's atom in l
    X = [np.take_along_axis(first, atom, 1)]                            # (K, L) its values, and
    X += [np.sort(x, axis=1)[:, r] for x, r in zip(rest, ranks[1:])]     # the others': M (K, L)
    if part == "tuple":
        c = _barycentric(X, lam)                                        # (K, L) cost of each segment
    else:
        b = sum(w * x for w, x in zip(lam[1:], X[1:])) / (1 - lam[0])    # (K, L) experts' barycenter
        c = lam[0] * (1 - lam[0]) * (X[0] - b) ** 2                      # κ (x_0 − b)²
    costs = _to_atoms(masses * c, atom, first.shape[1])                 # (K, n_0) Σ_{l ∋ i} w_l c_l
    return costs.reshape(np.shape(vals[0]))


def multimarginal_cost(measures, weights=None):
    """1D multi-marginal MW² with the barycentric cost (the sum of mw2_1d_costs): float, or (K,) by row.

    MW² = ∫₀¹ c(F_0⁻¹(q), ..., F_P⁻¹(q)) dq = ½ Σ_{i,j} λ_i λ_j W2²(μ_i, μ_j), F_p⁻¹ the quantile functions.
    Paper Eq. (3), corrected: λ_j weighs measure j, every measure adds its term, 1/T per rank.
    Parameters
    ----------
    measures, weights : as in mw2_1d_costs.
    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> mus, lam = [rng.normal(size=3), rng.normal(size=4), rng.normal(size=2)], np.array([0.5, 0.3, 0.2])
    >>> pair = sum(lam[i] * lam[j] * w2_1d_costs(mus[i], mus[j]).sum() for i in range(3) for j in range(i))
    >>> print(bool(np.isclose(multimarginal_cost(mus, lam), pair)))
    True
    """
    return mw2_1d_costs(measures, weights).sum(axis=-1)


def sliced_mw2_squared(measures, theta, weights=None):
    """Monte Carlo squared sliced multi-marginal 2-Wasserstein SMW² (a float, no square root).

    SMW²(μ_0..μ_P) ≈ (1/K) Σ_k MW²(θ_k#μ_0, ..., θ_k#μ_P), paper Eq. (4), each MW² a multimarginal_cost.
    Parameters
    ----------
    measures, theta : list of >= 2 array_like (n_p, d), any sizes; array_like (K, d), unit rows.
    weights : array_like, shape (len(measures),), optional; λ, uniform if None.
    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> mus = [rng.normal(size=(T, 2)) for T in (10, 7, 13)]; theta = sample_directions(6, 2, rng)
    >>> pair = sum(sliced_w2_squared(mus[i], mus[j], theta) for i in range(3) for j in range(i))
    >>> print(bool(np.isclose(sliced_mw2_squared(mus, theta), pair / 9)))   # ½ Σ_ij λ_i λ_j SW2²
    True
    """
    clouds = _clouds(measures, "measures", minimum=2)
    theta = _directions(theta, clouds[0].shape[1])
    lam = _simplex(weights, len(clouds), "weights")
    total = 0.0
    for block in _direction_blocks(theta, clouds):                       # θ_k, (k, d) at a time
        mw2 = multimarginal_cost([block @ x.T for x in clouds], lam)      # (k,) MW² per direction
        total += mw2.sum()
    return float(total / len(theta))                                     # (1/K) Σ_k


def sliced_mw2_costs(agent, experts, theta, weights=None, part="tuple"):
    """SMMOTIL per-state cost: each agent state's share of the Monte Carlo SMW²(μ^a, μ_1..μ_P).

    C_t = (1/K) Σ_k c^k_t, c^k_t the mw2_1d_costs of u^k_t among the projected experts; ``part="tuple"``
    sums to sliced_mw2_squared([agent, *experts], ...), ``part="agent"`` is the agent-dependent term.
    Paper Eq. (6), corrected: (i) (1/P) Σ_{j=1..P+1} is no barycenter: the target is the experts' barycenter b
    (barycentric_cost; the mean of all P + 1 measures, agent included, shrinks the gap by (P/(P + 1))²); (ii)
    the prefactor 1/(PK) becomes 1/K × atom mass × κ; (iii) η depends on the expert and the direction; (iv)
    the costs sum to SMW² only for the full tuple cost, not after a reward.
    Parameters
    ----------
    agent, theta : array_like, shapes (n, d) (states in time order) and (K, d) (unit rows).
    experts : list of array_like, each (T_p, d); P >= 1 trajectories of any lengths.
    weights, part : array_like (P + 1,), λ agent first, uniform if None; {"tuple", "agent"} (λ_a < 1).
    Returns costs (n,), in the agent's time order.
    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> agent = rng.normal(size=(20, 3)); experts = [rng.normal(size=(T, 3)) for T in (20, 15, 26)]
    >>> theta = sample_directions(10, 3, rng); mus = [agent, *experts]
    >>> pair = sum(sliced_w2_squared(mus[i], mus[j], theta) for i in range(4) for j in range(i))
    >>> print(bool(np.isclose(sliced_mw2_costs(agent, experts, theta).sum(), pair / 16)))
    True
    """
    agent, experts, theta = _check_sliced(agent, experts, theta, experts=True)
    lam = _weights_for(weights, len(experts) + 1, part)
    measures = [agent, *experts]
    costs = np.zeros(len(agent))                                         # (n,)
    for block in _direction_blocks(theta, measures):                     # θ_k, (k, d) at a time
        projected = [block @ x.T for x in measures]                      # P + 1 arrays (k, T_p)
        costs += mw2_1d_costs(projected, lam, part).sum(axis=0)          # Σ_k c^k_t
    return costs / len(theta)                                            # (1/K) Σ_k


def length_weights(demonstrations):
    """SMMOTIL's λ by demonstration length, agent first: (T̄, T_1, ..., T_P)/(T̄ + Σ_p T_p), T̄ = Σ_p T_p/P.

    Expert p weighs T_p, as in concatenating; the agent keeps the paper's λ_a = 1/(P + 1) (an expert of mean
    length): κ stays, only the barycenter b = Σ_p T_p x_p/Σ_q T_q moves. Equal lengths give the equal λ bit for
    bit (T/((P + 1)T), like 1/(P + 1), is one correctly rounded division).
    Parameters
    ----------
    demonstrations : list of array_like, each (T_p, d); only the lengths are read.
    Examples
    --------
    >>> rng = np.random.default_rng(0); mus = [rng.normal(size=(T, 2)) for T in (12, 2, 30)]
    >>> theta, lam = sample_directions(6, 2, rng), length_weights(mus[1:])
    >>> pair = sum(lam[i] * lam[j] * sliced_w2_squared(mus[i], mus[j], theta) for i in range(3) for j in range(i))
    >>> print(bool(np.isclose(sliced_mw2_squared(mus, theta, lam), pair)))   # ½ Σ_ij λ_i λ_j SW2²
    True
    """
    T = np.array([len(c) for c in _clouds(demonstrations, "demonstrations")], dtype=np.float64)  # (P,)
    w = np.concatenate([[T.mean()], T])  # (P + 1,) T̄, T_1..T_P
    return w / w.sum()


def barycenter_w2_costs(agent, experts, theta, weights=None):
    """SMMOTIL's agent cost in SCOTIL's units: per-state sliced W2² to the experts' barycenter.

    The barycenter identity: with ν̄_k the 1D W2 barycenter of the projected experts [5], of quantile
    function b^k = Σ_{p≥1} λ_p F⁻¹_{p,k}/(1 − λ_a), in each direction θ_k

        MW²(θ_k#μ^a, θ_k#μ_1, ..., θ_k#μ_P) = κ W2²(θ_k#μ^a, ν̄_k) + Σ_{p≥1} λ_p W2²(θ_k#μ_p, ν̄_k)

    (κ the agent factor). Only the first term depends on the agent: SMMOTIL minimises the sliced W2² to the
    experts' barycenter (paper Sec. 3.2). Returned: that term per state over κ, (n,), summing to (1/K) Σ_k W2².
    Parameters
    ----------
    agent, experts, theta, weights : as in sliced_mw2_costs (λ_a < 1).
    Examples
    --------
    >>> rng = np.random.default_rng(0); agent, experts = rng.normal(size=(12, 2)), rng.normal(size=(3, 12, 2))
    >>> theta = sample_directions(8, 2, rng)
    >>> bary = np.mean([np.sort(theta @ e.T, axis=1) for e in experts], axis=0)   # (K, T) quantiles
    >>> ref = w2_1d_costs(theta @ agent.T, bary).mean(axis=0)
    >>> print(bool(np.allclose(barycenter_w2_costs(agent, experts, theta), ref)))
    True
    """
    agent, experts, theta = _check_sliced(agent, experts, theta, experts=True)
    lam = _weights_for(weights, len(experts) + 1, "agent")
    return sliced_mw2_costs(agent, experts, theta, lam, "agent") / (lam[0] * (1 - lam[0]))


# ---- Sec. 3.3: from costs to RL rewards --------------------------------------------------
def cost_to_reward(costs, n, alpha=REWARD_ALPHA, beta=REWARD_BETA, transform="exp"):
    """Imitation rewards from per-state costs: α·exp(−β·n·c_t) (``"exp"``) or −n·c_t (``"negative"``).

    n·c_t undoes the atom mass 1/n: a squared projected gap, of order ‖Δ‖²/d for a standardised gap Δ.
    ``"exp"`` lies in (0, α], PWIL-style [3] (α = β = 5 there); β = 0 is the constant-reward control. The
    paper feeds the cost itself as the reward (Eq. 5, 6), which rewards moving away from the experts.
    Parameters
    ----------
    costs : array_like, shape (n_states,), >= 0; the rewards have the same shape.
    n : int, the agent atoms whose mass 1/n the costs carry (normally ``len(costs)``).
    alpha, beta, transform : float > 0, float >= 0, {"exp", "negative"}.
    Examples
    --------
    >>> c = np.array([0.0, 0.01, 0.02])
    >>> print(bool(np.allclose(cost_to_reward(c, 100), np.exp(-np.array([0.0, 1.0, 2.0])))))
    True
    """
    c = _array(costs, "costs", "(n_states,)", (1,))
    if c.min() < 0:
        raise ValueError(f"costs must be >= 0 (costs, not rewards), got minimum {float(c.min())!r}")
    _check_int("n", n, 1)
    _check_transform(alpha, beta, transform)
    return float(alpha) * np.exp(-float(beta) * n * c) if transform == "exp" else -n * c


@dataclasses.dataclass(frozen=True, eq=False)
class Standardizer:
    """State map z = (s − mean)/std, with the pooled experts' mean and std (floored at STD_FLOOR).

    Make it with fit; transform maps agent and expert states alike. A coordinate constant over the experts
    gets std = STD_FLOOR, magnifying an agent gap there 10⁶ times (imitation_reward_fn leaves it out).

    Examples
    --------
    >>> s = Standardizer.fit([np.array([[0.0, 1.0], [2.0, 1.0]]), np.array([[4.0, 1.0]])])
    >>> print(bool(np.allclose(s.transform([[2.0, 1.0]]), 0.0)) and s.std[1] == STD_FLOOR)
    True
    """

    mean: np.ndarray
    """Per-coordinate mean of the pooled expert states, shape (d,)."""
    std: np.ndarray
    """Per-coordinate population std of the pooled states floored at STD_FLOOR, shape (d,)."""

    def __post_init__(self):
        mean = _array(self.mean, "mean", "(d,)", (1,))
        std = _array(self.std, "std", f"({len(mean)},) like mean", (1,), len(mean))
        if std.min() <= 0:
            raise ValueError(f"std must be > 0 in every coordinate (fit floors it), got {float(std.min())!r}")

    @classmethod
    def fit(cls, demonstrations):
        """Fit on the pooled states of ``demonstrations`` (a list of (T_p, d) arrays)."""
        pool = np.concatenate(_clouds(demonstrations, "demonstrations"))
        return cls(pool.mean(axis=0), np.maximum(pool.std(axis=0), STD_FLOOR))

    def transform(self, states):
        """Standardise ``states`` of shape (n, d) or (d,); returns an array of the same shape."""
        d = len(self.mean)
        return (_array(states, "states", f"(n, {d}) or ({d},)", (1, 2), d) - self.mean) / self.std


def imitation_reward_fn(method, demonstrations, rng, *, n_directions=50, alpha=REWARD_ALPHA,
                        beta=REWARD_BETA, transform="exp", smmotil_part="agent", scotil_atoms=200,
                        scotil_exact_pool=False, expert_weights=None):
    """The episode-end reward function of SCOTIL or SMMOTIL (paper Sec. 3.3).

    States are standardised (Standardizer); SCOTIL's expert measure is drawn once, here, from ``rng``
    (concatenate_and_subsample, or the whole pool). Each call draws K fresh directions from its own ``rng``
    (unbiased Monte Carlo) and applies cost_to_reward: owning no random state, reward_fn depends on the
    states and that ``rng`` only. SMMOTIL's costs are in SCOTIL's W2² units (over κ): ``smmotil_part="agent"``
    is barycenter_w2_costs, ``"tuple"`` adds the experts' spread. A coordinate constant in every expert (std
    <= STD_FLOOR) is left out with a UserWarning: no spread to measure a gap against (see Standardizer).
    Parameters
    ----------
    method, demonstrations : {"scotil", "smmotil"}; list of array_like, each (T_p, d), the P experts' states.
    rng : seed or Generator, for SCOTIL's subsample only.
    n_directions : int, K (paper: 50); alpha, beta, transform: as in cost_to_reward.
    smmotil_part, scotil_atoms, scotil_exact_pool : {"agent", "tuple"}; int (paper: T = 200); bool.
    expert_weights : {"length", "equal"}, or None for each method's PAPER_WEIGHTS; SCOTIL: that of
        concatenate_and_subsample (with replacement if "equal"); SMMOTIL: λ = length_weights or 1/(P + 1).
    Returns reward_fn, ``reward_fn(next_observations (n, d), rng) -> rewards (n,)``, in time order.
    Examples
    --------
    >>> demos = [np.random.default_rng(p).normal(size=(200, 4)) for p in range(5)]
    >>> reward_fn = imitation_reward_fn("smmotil", demos, 0)
    >>> near, far = reward_fn(demos[0], 1).mean(), reward_fn(demos[0] + 3.0, 1).mean()  # seeds of the calls
    >>> print(bool(1.0 >= near > 0.9 > 0.1 > far > 0.0))
    True
    """
    _check_choice("method", method, ("scotil", "smmotil"))
    _check_int("n_directions", n_directions, 1)
    _check_transform(alpha, beta, transform)
    _check_choice("smmotil_part", smmotil_part, ("agent", "tuple"))
    _check_int("scotil_atoms", scotil_atoms, 1)
    _check_bool("scotil_exact_pool", scotil_exact_pool)
    by = PAPER_WEIGHTS[method] if expert_weights is None else expert_weights
    _check_choice("expert_weights", by, ("length", "equal"))
    if method == "scotil" and scotil_exact_pool and by == "equal":  # the exact pool weighs by length
        raise ValueError("scotil_exact_pool must be False for expert_weights='equal' (a subsample), got True")
    demos = _clouds(demonstrations, "demonstrations")
    if method == "scotil" and not scotil_exact_pool and by == "length" and scotil_atoms > sum(map(len, demos)):
        raise ValueError(f"scotil_atoms must be <= the {sum(map(len, demos))} pooled expert states, "
                         f"got {scotil_atoms}: draw fewer, or set scotil_exact_pool=True")
    rng = _generator(rng)
    scaler = Standardizer.fit(demos)
    varies = scaler.std > STD_FLOOR  # (d,) the coordinates kept in the cost
    if not varies.any():
        raise ValueError("demonstrations must vary in at least one coordinate, got constant states")
    if not varies.all():
        warnings.warn(f"demonstrations: coordinates {np.flatnonzero(~varies).tolist()} are constant in every "
                      f"expert (std <= STD_FLOOR) and are left out of the imitation cost", stacklevel=2)
    experts = [scaler.transform(s)[:, varies] for s in demos]
    if method == "scotil":  # one averaged demonstration per run, or the whole pool (ablation)
        target = (np.concatenate(experts) if scotil_exact_pool else
                  concatenate_and_subsample(experts, scotil_atoms, rng, by == "equal", by))
    lam = length_weights(experts) if by == "length" else None  # SMMOTIL's λ; None: 1/(P + 1)
    kappa = len(experts) / (len(experts) + 1) ** 2  # the agent factor λ_a(1 − λ_a), λ_a = 1/(P + 1) either way

    def reward_fn(next_observations, rng):
        d = len(scaler.mean)
        x = scaler.transform(_array(next_observations, "next_observations", f"(n, {d})", (2,), d))[:, varies]
        theta = sample_directions(n_directions, x.shape[1], rng)
        if method == "scotil":
            costs = sliced_w2_costs(x, target, theta)
        elif smmotil_part == "agent":
            costs = barycenter_w2_costs(x, experts, theta, lam)
        else:
            costs = sliced_mw2_costs(x, experts, theta, lam) / kappa  # the full tuple cost, the default part
        return cost_to_reward(costs, len(x), alpha, beta, transform)

    return reward_fn


# ---- Input checks of the public functions: shapes, finiteness, magnitude, simplex, types ----
def _array(x, name, shape, ndims, d=None, projected=False):
    """x as float64 with ndim in ndims, no empty axis, d columns if given, finite, |x| <= MAX_ABS."""
    try:
        arr = np.asarray(x)
    except ValueError as err:  # a ragged nested sequence
        raise ValueError(f"{name} must be an array of shape {shape}, got rows of different lengths") from err
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be an array of real numbers (float or int), got dtype {arr.dtype}")
    if arr.ndim not in ndims or 0 in arr.shape or (d is not None and arr.shape[-1] != d):
        raise ValueError(f"{name} must have shape {shape} with no empty axis, got shape {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    peak = max(arr.max(), -arr.min()) * (np.sqrt(arr.shape[-1]) if projected else 1.0)  # NaN stays
    if not np.isfinite(peak):
        bad = np.count_nonzero(~np.isfinite(arr))
        raise ValueError(f"{name} must contain only finite values, got {bad} NaN/inf entries: repair them")
    if peak > MAX_ABS:
        what = "max |entry| * sqrt(d)" if projected else "max |entry|"
        raise ValueError(f"{name} must have {what} <= {MAX_ABS:g} so squared gaps stay finite, got "
                         f"{peak:g}: standardise the states (e.g. with Standardizer)")
    return arr


def _clouds(clouds, name, d=None, minimum=1):
    """A list of (T_p, d) arrays: a list or tuple, or one (P, T, d) array stacking them."""
    if isinstance(clouds, np.ndarray) and clouds.ndim < 3:
        fix = f"wrap it in a list, [{name}]" if clouds.ndim == 2 else "states are rows: one (T_p, 1) array " \
              f"per demonstration, [{name}.reshape(-1, 1)]"
        raise ValueError(f"{name} must be a list of (T_p, d) arrays, got one array of shape {clouds.shape}: {fix}")
    clouds = list(clouds) if isinstance(clouds, np.ndarray) and clouds.ndim == 3 else clouds
    if not isinstance(clouds, (list, tuple)) or len(clouds) < minimum:
        raise ValueError(f"{name} must be a list of at least {minimum} (T_p, d) arrays, got {_given(clouds)}")
    d = np.shape(clouds[0])[-1] if d is None and np.ndim(clouds[0]) == 2 else d
    return [_array(c, f"{name}[{p}]", f"(T_p, {'d' if d is None else d})", (2,), d, projected=True)
            for p, c in enumerate(clouds)]


def _simplex(w, size, name):
    if w is None:
        return np.full(size, 1 / size)
    lam = _array(w, name, f"({size},)", (1,), size)
    tol = np.sqrt(np.finfo(np.result_type(np.asarray(w), np.float16)).eps)  # √ε of the input's float type
    if lam.min() < 0 or abs(lam.sum() - 1) > tol:
        raise ValueError(f"{name} must be >= 0 and sum to 1 (within {tol:.2g}), got minimum "
                         f"{float(lam.min())!r} and sum {float(lam.sum())!r}")
    return lam


def _directions(theta, d):
    directions = _array(theta, "theta", f"(K, {d})", (2,))
    if directions.shape[1] != d:
        swapped = ": K and d swapped? sample_directions takes K first" if len(directions) == d else ""
        raise ValueError(f"theta must have shape (K, {d}), one row per direction and a column per "
                         f"coordinate of the states, got shape {directions.shape}{swapped}")
    norms = np.linalg.norm(directions, axis=1)  # (K,)
    tol = np.sqrt(np.finfo(np.result_type(np.asarray(theta), np.float16)).eps)  # as in _simplex
    if np.abs(norms - 1).max() > tol:
        raise ValueError(f"theta rows must be unit vectors (|norm - 1| <= {tol:.2g}), got a row of norm "
                         f"{float(norms[np.argmax(np.abs(norms - 1))])!r}: divide each row by its norm")
    return directions


def _check_sliced(agent, expert, theta, experts=False):
    agent = _array(agent, "agent", "(n, d)", (2,), projected=True)
    d = agent.shape[1]
    if experts:
        return agent, _clouds(expert, "experts", d), _directions(theta, d)
    expert = _array(expert, "expert", f"(m, {d}) like agent", (2,), d, projected=True)
    return agent, expert, _directions(theta, d)


def _weights_for(weights, size, part):
    lam = _simplex(weights, size, "weights")
    _check_choice("part", part, ("tuple", "agent"))
    if part == "agent" and lam[0] >= 1:
        raise ValueError(f"weights[0] (the agent) must be < 1 for part='agent', got {float(lam[0])!r}")
    return lam


def _check_w2_1d(x, y, a, b):
    x = _array(x, "x", "(n,) or (K, n)", (1, 2))
    y = _array(y, "y", "(m,)" if x.ndim == 1 else f"({len(x)}, m) like x", (x.ndim,))
    if y.shape[:-1] != x.shape[:-1]:
        raise ValueError(f"y must have shape ({len(x)}, m), one row per row of x, got shape {y.shape}")
    if a is None and b is None:
        return x, y, None, None
    return x, y, _simplex(a, x.shape[-1], "x_weights"), _simplex(b, y.shape[-1], "y_weights")


def _check_measures(measures, weights, part):
    if not isinstance(measures, (list, tuple)) or len(measures) < 2:
        raise ValueError(f"measures must be a list of at least 2 arrays, got {_given(measures)}")
    vals = [_array(m, f"measures[{p}]", "(n_p,) or (K, n_p)", (1, 2)) for p, m in enumerate(measures)]
    for p, v in enumerate(vals):
        if v.shape[:-1] != vals[0].shape[:-1]:
            raise ValueError(f"measures[{p}] must have measures[0]'s rows {vals[0].shape[:-1]}, got {v.shape}")
    return vals, _weights_for(weights, len(vals), part)


def _check_transform(alpha, beta, transform):
    _check_choice("transform", transform, ("exp", "negative"))
    for name, value, allow_zero in (("alpha", alpha, False), ("beta", beta, True)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"{name} must be a real number, got {_given(value)}")
        if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value!r}")


def _generator(rng):
    """rng as a numpy.random.Generator, from whatever np.random.default_rng takes (NumPy SPEC 7)."""
    seeds = "None, an int >= 0, a SeedSequence, a BitGenerator or a Generator"
    if isinstance(rng, (bool, np.bool_)):  # default_rng(True) would quietly seed with 1
        raise TypeError(f"rng must be {seeds}, got bool {rng}")
    try:
        return np.random.default_rng(rng)
    except (TypeError, ValueError) as err:  # ValueError: a negative seed
        raise type(err)(f"rng must be {seeds}, got {_given(rng)}") from err


def _check_int(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= {minimum}, got {_given(value)}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def _check_bool(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {_given(value)}")
    return bool(value)


def _check_choice(name, value, options):
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {list(options)}, got {_given(value)}")


def _given(value):  # value for a message, on one line: its type, and its repr when that is short
    text = repr(value)
    return type(value).__name__ + (f" {text}" if len(text) <= 40 and "\n" not in text else "")
