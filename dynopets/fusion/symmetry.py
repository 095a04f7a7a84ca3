"""Symmetric objects: bring the absolute poses' free symmetry angle into agreement with the relative edges.

For an object with a continuous symmetry (a can, a bowl), ``T_o2c @ C(phi)`` is the same observation
for every angle ``phi`` about the symmetry axis, so the smoother's refined poses carry an arbitrary,
slowly wandering ``phi`` (it is unobservable from the images; ``docs/absolute.md``). The relative
edges, which track surface points, do carry the rotation about the axis. Fused as they are, the two
disagree by tens of degrees about the axis; the relative edges' translations, expressed in a rotated
object frame, then pull the fused poses centimetres off, and the chain criterion blames correct priors.

:func:`align_to_edges` removes the disagreement before the graph is built. An edge ``a -> b`` predicts
``T_o2c[b] = inv(Z_ab) @ T_o2c[a]`` (``docs/fusion.md``); the angle ``delta_ab`` that brings the
absolute pose of ``b`` nearest that prediction (:meth:`SymmetryGroup.axis_angle`, closed form) is,
by equivariance, the difference of the per-frame corrections: ``phi_b - phi_a = delta_ab``. The
corrections are the robust least-squares solution of these equations over the edge graph (a 1-D
angle synchronisation: spanning-tree initialisation, then Gauss-Newton on the wrapped residuals,
Huber-weighted, then Cauchy-weighted so that a wrong edge stops pulling), with each component's gauge set so that the circular mean correction is zero. The
aligned prior of frame ``k`` is ``T_o2c[k] @ C(phi_k)``: the same observation, in the relative
edges' angle. Discrete symmetries are left to the smoother (it keeps them consistent from frame to
frame, and a consistent flip agrees with every relative edge).
"""

from __future__ import annotations

from collections import deque

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.geometry.se3 import inv_T


def _wrap(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def _tree_init(n: int, pa: NDArray[np.int64], pb: NDArray[np.int64], delta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles propagated along a BFS spanning forest (``phi_b = phi_a + delta_ab``), roots at 0."""
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for a, b, d in zip(pa, pb, delta):
        adj[a].append((b, d))
        adj[b].append((a, -d))
    phi = np.zeros(n)
    seen = np.zeros(n, bool)
    for root in range(n):
        if seen[root] or not adj[root]:
            continue
        seen[root] = True
        queue = deque([root])
        while queue:
            a = queue.popleft()
            for b, d in adj[a]:
                if not seen[b]:
                    phi[b], seen[b] = phi[a] + d, True
                    queue.append(b)
    return phi


def synchronise_angles(
    n: int, pa: NDArray[np.int64], pb: NDArray[np.int64], delta: NDArray[np.float64], huber_rad: float, iterations: int = 10,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Robust solution of ``phi_b - phi_a = delta_ab (mod 2 pi)`` over a graph.

    Parameters
    ----------
    n : int
        Number of nodes.
    pa, pb : ndarray of int, shape (E,)
        Edge ends (node rows).
    delta : ndarray, shape (E,)
        Measured angle differences (rad).
    huber_rad : float
        Width of the robust weights (rad): Huber for the first half of the
        iterations, Cauchy for the second.
    iterations : int
        Gauss-Newton / IRLS iterations.

    Returns
    -------
    phi : ndarray, shape (N,)
        Per-node angle in (-pi, pi]; 0 for nodes in no edge. Each connected
        component's gauge is fixed by a zero circular mean.
    residual : ndarray, shape (E,)
        Final wrapped residuals ``phi_b - phi_a - delta_ab`` (rad).
    """
    pa, pb = np.asarray(pa, np.int64), np.asarray(pb, np.int64)
    delta = np.asarray(delta, np.float64)
    phi = _tree_init(n, pa, pb, delta)
    if len(pa) == 0:
        return phi, np.zeros(0)
    e = np.arange(len(pa))
    A = sp.csr_matrix((np.r_[-np.ones(len(pa)), np.ones(len(pa))], (np.r_[e, e], np.r_[pa, pb])), shape=(len(pa), n))
    ncomp, label = connected_components(sp.csr_matrix((np.ones(len(pa)), (pa, pb)), shape=(n, n)), directed=False)
    linked = np.zeros(n, bool)
    linked[pa] = linked[pb] = True
    # one weak gauge row per component (its first linked node); removed exactly afterwards by the circular mean
    first = np.full(ncomp, -1)
    for k in np.flatnonzero(linked)[::-1]:
        first[label[k]] = k
    gauge = sp.csr_matrix((np.ones(int((first >= 0).sum())), (first[first >= 0], first[first >= 0])), shape=(n, n))
    pad = sp.diags((~linked).astype(np.float64))
    for it in range(iterations):
        r = _wrap(A @ phi - delta)
        a = np.abs(r)
        if it < iterations // 2:  # Huber (convex) to get near, then Cauchy (redescending) so a wrong edge stops pulling
            w = np.where(a <= huber_rad, 1.0, huber_rad / np.maximum(a, 1e-300))
        else:
            w = 1.0 / (1.0 + (a / huber_rad) ** 2)
        N = (A.T @ sp.diags(w) @ A + gauge + pad).tocsc()
        step = spsolve(N, -(A.T @ (w * r)))
        phi = phi + step
        if np.max(np.abs(step)) < 1e-10 and it >= iterations // 2:
            break
    for c in range(ncomp):
        m = (label == c) & linked
        if m.any():
            phi[m] -= np.arctan2(np.sin(phi[m]).mean(), np.cos(phi[m]).mean())
    phi[~linked] = 0.0
    return _wrap(phi), _wrap(A @ phi - delta)


def align_to_edges(
    T_o2c: NDArray[np.float64], use: NDArray[np.bool_], pa: NDArray[np.int64], pb: NDArray[np.int64],
    Z: NDArray[np.float64], sym: SymmetryGroup, huber_deg: float = 2.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Rotate each absolute pose about the continuous symmetry axis into the relative edges' angle.

    Parameters
    ----------
    T_o2c : ndarray, shape (N, 4, 4)
        Absolute poses per node.
    use : ndarray of bool, shape (N,)
        Nodes whose absolute pose exists.
    pa, pb : ndarray of int, shape (E,)
        Rows of the edge ends.
    Z : ndarray, shape (E, 4, 4)
        ``Z_ab = T_o2c[a] @ inv(T_o2c[b])``.
    sym : SymmetryGroup
    huber_deg : float
        Huber width of the angle synchronisation (deg).

    Returns
    -------
    T_aligned : ndarray, shape (N, 4, 4)
        ``T_o2c @ C(phi)``; the input where there is no continuous symmetry or no edge.
    phi_deg : ndarray, shape (N,)
        Applied rotation about the axis (deg).
    residual_deg : ndarray, shape (E,)
        Edge residuals about the axis after the alignment (deg); NaN for edges not used.
    """
    n = len(T_o2c)
    res = np.full(len(pa), np.nan)
    if sym.axis is None or len(pa) == 0:
        return T_o2c.copy(), np.zeros(n), res
    ok = use[pa] & use[pb]
    a, b = pa[ok], pb[ok]
    delta = sym.axis_angle(T_o2c[b], inv_T(Z[ok]) @ T_o2c[a])
    phi, r = synchronise_angles(n, a, b, delta, np.radians(huber_deg))
    phi[~use] = 0.0
    res[ok] = np.degrees(r)
    return T_o2c @ sym.continuous(phi), np.degrees(phi), res
