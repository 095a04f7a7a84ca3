"""The pose graph: absolute priors + relative between-factors, solved with GTSAM's LM.

Nodes are ``X_i = T_c2o[i] = inv(T_o2c[i])``, keyed by the frame index. GTSAM's
``PriorFactorPose3(P)`` has error ``Log(inv(P) @ X)`` and ``BetweenFactorPose3(Z)``
has error ``Log(inv(Z) @ inv(X_i) @ X_j)``, both in the ``[omega, v]`` local
tangent. A local perturbation of a node, ``X @ exp(xi)``, is the left (camera
frame) perturbation ``exp(-xi) @ T_o2c`` of the annotation, so information and
covariance in the node tangent are about the camera origin, in camera axes.
See docs/fusion.md for the derivation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import gtsam
import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.config import GraphParams, LMParams
from dynopets.fusion.errors import FusionError
from dynopets.fusion.text import frame_ranges  # noqa: F401  (re-exported)
from dynopets.geometry.se3 import adjoint, inv_T


def prior_information(
    T_o2c: NDArray[np.float64], lam: NDArray[np.float64], frame: str, rot_scale: float = 1.0,
) -> NDArray[np.float64]:
    """6x6 prior information in the node tangent from a diagonal ``lam * diag(s, s, s, 1, 1, 1)``.

    Parameters
    ----------
    T_o2c : ndarray, shape (N, 4, 4)
        Prior poses (the linearisation point of the prior).
    lam : ndarray, shape (N,)
        Diagonal value (1/rad^2 and 1/m^2); 0 gives a zero matrix.
    frame : {'object', 'camera'}
        ``'camera'``: ``D = lam * diag(s, s, s, 1, 1, 1)`` directly on the node tangent (left
        perturbation of ``T_o2c`` about the camera origin). ``'object'``: ``D`` on the right
        perturbation ``T_o2c @ exp(eta)`` (about the object origin). With
        ``xi = -Ad(T_o2c) @ eta`` the node information is ``Ad(T_c2o)^T @ D @ Ad(T_c2o)``.
    rot_scale : float
        ``s``: the rotation block's information relative to the translation block's (1 = the
        paper's isotropic diagonal).

    Returns
    -------
    info : ndarray, shape (N, 6, 6)
    """
    lam = np.asarray(lam, dtype=np.float64)
    D = np.diag(np.r_[np.full(3, float(rot_scale)), np.ones(3)])
    if frame == "camera":
        return lam[:, None, None] * np.broadcast_to(D, (len(lam), 6, 6))
    if frame != "object":
        raise FusionError(f"prior_frame must be 'object' or 'camera', got {frame!r}")
    A = adjoint(inv_T(T_o2c))
    return lam[:, None, None] * np.einsum("nki,kl,nlj->nij", A, D, A)


def components(frames: NDArray[np.int64], ei: NDArray[np.int64], ej: NDArray[np.int64]) -> NDArray[np.int64]:
    """Connected components of the relative-edge graph (union-find).

    Parameters
    ----------
    frames : ndarray of int, shape (N,)
        Node frame indices (unique).
    ei, ej : ndarray of int, shape (E,)
        Edge endpoints (frame indices, all in ``frames``).

    Returns
    -------
    label : ndarray of int, shape (N,)
        Component label per node, numbered in order of first appearance.
    """
    pos = {int(f): k for k, f in enumerate(frames)}
    parent = np.arange(len(frames))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in zip(ei, ej):
        ra, rb = find(pos[int(a)]), find(pos[int(b)])
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(k) for k in range(len(frames))])
    _, label = np.unique(roots, return_inverse=True)
    return label.astype(np.int64)


def check_constrained(
    frames: NDArray[np.int64], has_prior: NDArray[np.bool_], ei: NDArray[np.int64], ej: NDArray[np.int64]
) -> None:
    """Raise before optimising if some frames cannot be determined.

    Every connected component of the relative-edge graph needs at least one
    absolute prior; a frame with neither prior nor edge is its own component.

    Raises
    ------
    FusionError
        Naming the unconstrained frames.
    """
    label = components(frames, ei, ej)
    anchored = np.zeros(label.max() + 1 if len(label) else 0, dtype=bool)
    np.logical_or.at(anchored, label, has_prior)
    bad = ~anchored[label]
    if bad.any():
        deg = np.zeros(len(frames), int)
        pos = {int(f): k for k, f in enumerate(frames)}
        for a, b in zip(ei, ej):
            deg[pos[int(a)]] += 1
            deg[pos[int(b)]] += 1
        lonely = frames[bad & (deg == 0)]
        rest = frames[bad & (deg > 0)]
        msg = ["the pose graph is under-constrained (no absolute prior reaches these frames):"]
        if len(lonely):
            msg.append(f"  frames with no prior and no relative edge: {frame_ranges(lonely)}")
        if len(rest):
            msg.append(f"  frames in components connected by relative edges but without any prior: {frame_ranges(rest)}")
        msg.append("fix: do not drop every prior of a segment (overrides), or supply relative edges linking it to a frame with a prior")
        raise FusionError("\n".join(msg))


def initial_values(
    frames: NDArray[np.int64], T_c2o_prior: NDArray[np.float64], has_prior: NDArray[np.bool_],
    ei: NDArray[np.int64], ej: NDArray[np.int64], Z: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Initial node values: the prior where present, else propagated along edges (BFS).

    Returns
    -------
    X0 : ndarray, shape (N, 4, 4)
        ``T_c2o`` per node.
    """
    pos = {int(f): k for k, f in enumerate(frames)}
    adj: list[list[tuple[int, NDArray[np.float64]]]] = [[] for _ in frames]
    for a, b, z in zip(ei, ej, Z):
        pa, pb = pos[int(a)], pos[int(b)]
        adj[pa].append((pb, z))  # X_b = X_a @ Z
        adj[pb].append((pa, inv_T(z)))  # X_a = X_b @ inv(Z)
    X = np.array(T_c2o_prior, dtype=np.float64)
    known = np.asarray(has_prior, dtype=bool).copy()
    queue = deque(np.flatnonzero(known).tolist())
    while queue:
        a = queue.popleft()
        for b, z in adj[a]:
            if not known[b]:
                X[b] = X[a] @ z
                known[b] = True
                queue.append(b)
    return X


def _noise(info: NDArray[np.float64], kernel: str, k: float):
    base = gtsam.noiseModel.Gaussian.Information(np.ascontiguousarray(info))
    if kernel == "none":
        return base
    est = {"huber": gtsam.noiseModel.mEstimator.Huber, "cauchy": gtsam.noiseModel.mEstimator.Cauchy}[kernel]
    return gtsam.noiseModel.Robust.Create(est.Create(k), base)


def build_graph(
    frames: NDArray[np.int64], T_c2o_prior: NDArray[np.float64], prior_info: NDArray[np.float64],
    has_prior: NDArray[np.bool_], ei: NDArray[np.int64], ej: NDArray[np.int64], Z: NDArray[np.float64],
    edge_info: NDArray[np.float64], params: GraphParams,
) -> gtsam.NonlinearFactorGraph:
    """Assemble the factor graph.

    Parameters
    ----------
    frames : ndarray of int, shape (N,)
        Node keys (frame indices).
    T_c2o_prior : ndarray, shape (N, 4, 4)
        Prior node values ``inv(T_o2c)``; ignored where ``has_prior`` is False.
    prior_info : ndarray, shape (N, 6, 6)
        Prior information in the node tangent (see :func:`prior_information`).
    has_prior : ndarray of bool, shape (N,)
    ei, ej, Z, edge_info : relative edges (accepted only): frame indices (E,),
        measurements ``Z_ij = inv(X_i) @ X_j`` (E, 4, 4), information (E, 6, 6).
    params : GraphParams
        Robust kernels.

    Returns
    -------
    graph : gtsam.NonlinearFactorGraph
        Priors first (in node order), then edges (in input order).
    """
    h = np.asarray(has_prior, dtype=bool)
    g = add_priors(gtsam.NonlinearFactorGraph(), np.asarray(frames)[h], np.asarray(T_c2o_prior)[h], np.asarray(prior_info)[h],
                   params.robust_kernel, params.robust_k)
    for a, b, z, L in zip(ei, ej, Z, edge_info):
        g.add(gtsam.BetweenFactorPose3(int(a), int(b), gtsam.Pose3(z), _noise(L, params.relative_robust_kernel, params.relative_robust_k)))
    return g


def add_priors(
    graph: gtsam.NonlinearFactorGraph, keys: NDArray[np.int64], X: NDArray[np.float64], info: NDArray[np.float64],
    kernel: str, k: float,
) -> gtsam.NonlinearFactorGraph:
    """Append prior factors (e.g. depth anchors) to ``graph``, in place.

    Parameters
    ----------
    graph : gtsam.NonlinearFactorGraph
    keys : ndarray of int, shape (M,)
        Node keys (frame indices).
    X : ndarray, shape (M, 4, 4)
        Prior node values ``T_c2o``.
    info : ndarray, shape (M, 6, 6)
        Information in the node tangent ``[omega, v]``.
    kernel : {'none', 'huber', 'cauchy'}
    k : float
        Kernel width.

    Returns
    -------
    graph : gtsam.NonlinearFactorGraph
        The same object.
    """
    for f, x, L in zip(keys, X, info):
        graph.add(gtsam.PriorFactorPose3(int(f), gtsam.Pose3(x), _noise(L, kernel, k)))
    return graph


def values_from(frames: NDArray[np.int64], X: NDArray[np.float64]) -> gtsam.Values:
    """``gtsam.Values`` holding ``Pose3(X[k])`` at key ``frames[k]``."""
    v = gtsam.Values()
    for f, x in zip(frames, X):
        v.insert(int(f), gtsam.Pose3(x))
    return v


def poses_from(frames: NDArray[np.int64], values: gtsam.Values) -> NDArray[np.float64]:
    """Node values as an array, shape (N, 4, 4)."""
    return np.stack([values.atPose3(int(f)).matrix() for f in frames])


@dataclass
class LMResult:
    """Outcome of one LM solve.

    Attributes
    ----------
    X : ndarray, shape (N, 4, 4)
        Optimised ``T_c2o`` per node.
    values : gtsam.Values
    iterations : int
    initial_error, final_error : float
        GTSAM's graph error ``0.5 * sum ||whitened residual||^2`` (robust loss where a kernel is set).
    """

    X: NDArray[np.float64]
    values: gtsam.Values
    iterations: int
    initial_error: float
    final_error: float


def lm_params(p: LMParams) -> gtsam.LevenbergMarquardtParams:
    """Translate :class:`LMParams` into ``gtsam.LevenbergMarquardtParams``."""
    lp = gtsam.LevenbergMarquardtParams()
    lp.setMaxIterations(p.max_iterations)
    lp.setRelativeErrorTol(p.relative_error_tol)
    lp.setAbsoluteErrorTol(p.absolute_error_tol)
    lp.setErrorTol(p.error_tol)
    lp.setlambdaInitial(p.lambda_initial)
    lp.setlambdaFactor(p.lambda_factor)
    lp.setlambdaUpperBound(p.lambda_upper_bound)
    lp.setlambdaLowerBound(p.lambda_lower_bound)
    lp.setDiagonalDamping(p.diagonal_damping)
    return lp


def solve(graph: gtsam.NonlinearFactorGraph, frames: NDArray[np.int64], X0: NDArray[np.float64], p: LMParams) -> LMResult:
    """Levenberg-Marquardt from ``X0``.

    Parameters
    ----------
    graph : gtsam.NonlinearFactorGraph
    frames : ndarray of int, shape (N,)
    X0 : ndarray, shape (N, 4, 4)
        Initial ``T_c2o`` per node.
    p : LMParams

    Returns
    -------
    result : LMResult
    """
    init = values_from(frames, X0)
    opt = gtsam.LevenbergMarquardtOptimizer(graph, init, lm_params(p))
    e0 = graph.error(init)
    values = opt.optimize()
    return LMResult(poses_from(frames, values), values, int(opt.iterations()), float(e0), float(graph.error(values)))


def marginal_covariances(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, frames: NDArray[np.int64]) -> NDArray[np.float64]:
    """Per-node marginal covariance in the node tangent ``[omega, v]``.

    This is also the covariance of the camera-frame left perturbation
    ``T_o2c_true = exp(eps) @ T_o2c``.

    Returns
    -------
    cov : ndarray, shape (N, 6, 6)
        rad^2, rad*m, m^2.

    Raises
    ------
    FusionError
        If GTSAM finds the linearised system singular.
    """
    try:
        m = gtsam.Marginals(graph, values)
        return np.stack([m.marginalCovariance(int(f)) for f in frames])
    except RuntimeError as e:  # indeterminant linear system
        raise FusionError(f"marginal covariances failed: the linearised graph is singular ({e}); check information matrices") from None
