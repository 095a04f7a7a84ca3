"""Object symmetry groups (BOP ``models_info``) and the nearest-equivalent remap.

A symmetry ``S`` (4x4, frame ``o`` to itself) leaves the object's appearance
unchanged, so ``T_o2c`` and ``T_o2c @ S`` are the same observation. As in the
BOP toolkit (``misc.get_symmetry_transformations``), the group is the set of
``C(phi) @ D_i`` with ``D_i`` the discrete symmetries (identity included) and
``C(phi)`` the rotation by ``phi`` about a continuous-symmetry axis ``a``
through the point ``c`` (``offset``): ``C = [R_a(phi), c - R_a(phi) c]``.

:meth:`SymmetryGroup.nearest` maps a measured pose to the group element that
lies nearest a reference (the filter prediction). For the continuous part the
rotation angle is closed form: with ``M = R_D R_ref^T R_z`` and Rodrigues'
formula, ``trace(M R_a(phi)) = A cos(phi) + B sin(phi) + a^T M a`` where
``A = tr(M) - a^T M a`` and ``B = tr(M [a]x)``; it is maximal (geodesic angle
minimal) at ``phi = atan2(B, A)``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dynopets.absolute.errors import AbsoluteError
from dynopets.geometry import is_rotation, make_T, so3_exp, so3_log
from dynopets.geometry.se3 import skew


@dataclass
class SymmetryGroup:
    """A symmetry group in the object frame (metres).

    Attributes
    ----------
    discrete : ndarray, shape (M, 4, 4)
        Discrete symmetries, ``discrete[0]`` is the identity.
    axis : ndarray, shape (3,) or None
        Unit axis of the continuous symmetry, if any.
    offset : ndarray, shape (3,)
        A point on the continuous axis (m).
    """

    discrete: NDArray[np.float64] = field(default_factory=lambda: np.eye(4)[None])
    axis: NDArray[np.float64] | None = None
    offset: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    @property
    def trivial(self) -> bool:
        """True for an asymmetric object."""
        return self.axis is None and len(self.discrete) == 1

    @classmethod
    def from_models_info(cls, path: str | os.PathLike, obj_id: int | None = None) -> "SymmetryGroup":
        """Read the symmetries of one object from a BOP ``models_info.json``.

        Parameters
        ----------
        path : path
            ``models_info.json``: ``{"<obj_id>": {"symmetries_discrete": [[16 floats]...],
            "symmetries_continuous": [{"axis": [3], "offset": [3]}]}}``; translations in mm.
        obj_id : int, optional
            The object's key; None takes the only entry (an error if there are several).

        Returns
        -------
        group : SymmetryGroup
        """
        path = Path(path)
        if not path.exists():
            raise AbsoluteError(f"{path}: models_info file not found (the CAD stage writes it)")
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise AbsoluteError(f"{path}: line {e.lineno}: invalid JSON ({e.msg})") from None
        if obj_id is None:
            if len(doc) != 1:
                raise AbsoluteError(f"{path}: {len(doc)} objects ({sorted(doc)}); name one (obj_id / --obj-id)")
            obj_id = int(next(iter(doc)))
        info = doc.get(str(obj_id))
        if info is None:
            raise AbsoluteError(f"{path}: no entry for obj_id {obj_id}; entries: {sorted(doc)}")
        return cls.from_info(info, f"{path}: obj {obj_id}")

    @classmethod
    def from_info(cls, info: dict, where: str = "models_info") -> "SymmetryGroup":
        """Build the group from one BOP ``models_info`` entry (translations in mm).

        Parameters
        ----------
        info : dict
            With optional ``symmetries_discrete`` (lists of 16 floats, row-major 4x4)
            and ``symmetries_continuous`` (``{"axis": [3], "offset": [3]}``).
        where : str
            Used in error messages.
        """
        mats = [np.eye(4)]
        for k, s in enumerate(info.get("symmetries_discrete", [])):
            S = np.asarray(s, dtype=np.float64).reshape(4, 4)
            S[:3, 3] *= 1e-3
            if not is_rotation(S[:3, :3], 1e-4):
                raise AbsoluteError(f"{where}: symmetries_discrete[{k}] is not a rotation")
            U, _, Vt = np.linalg.svd(S[:3, :3])
            S[:3, :3] = U @ Vt
            mats.append(S)
        cont = info.get("symmetries_continuous", [])
        axis, offset = None, np.zeros(3)
        if len(cont) > 1:
            raise AbsoluteError(f"{where}: more than one continuous symmetry (a sphere?) is not supported")
        if cont:
            a = np.asarray(cont[0]["axis"], dtype=np.float64)
            if not np.isfinite(a).all() or np.linalg.norm(a) < 1e-9:
                raise AbsoluteError(f"{where}: symmetries_continuous[0].axis is zero or NaN")
            axis = a / np.linalg.norm(a)
            offset = np.asarray(cont[0].get("offset", [0, 0, 0]), dtype=np.float64) * 1e-3
        return cls(np.stack(mats), axis, offset)

    def continuous(self, phi: NDArray[np.float64]) -> NDArray[np.float64]:
        """Continuous symmetry transforms ``C(phi)``, shape (N, 4, 4)."""
        phi = np.atleast_1d(np.asarray(phi, dtype=np.float64))
        if self.axis is None:
            return np.tile(np.eye(4), (len(phi), 1, 1))
        R = so3_exp(phi[:, None] * self.axis)
        return make_T(R, self.offset - R @ self.offset)

    def axis_angle(
        self, T_z: NDArray[np.float64], T_ref: NDArray[np.float64], D: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Angle ``phi`` of the continuous symmetry that brings ``T_z @ C(phi) @ D`` nearest ``T_ref`` in rotation.

        Closed form (module docstring). The map is equivariant: the angle for the
        reference ``T_ref @ C(psi)`` is this angle plus ``psi`` (``D`` = identity).

        Parameters
        ----------
        T_z, T_ref : ndarray, shape (N, 4, 4)
        D : ndarray, shape (4, 4), optional
            A discrete symmetry (default the identity).

        Returns
        -------
        phi : ndarray, shape (N,)
            Radians in (-pi, pi]; zeros without a continuous symmetry.
        """
        T_z = np.asarray(T_z, dtype=np.float64)
        if self.axis is None:
            return np.zeros(len(T_z))
        R_D = np.eye(3) if D is None else np.asarray(D, dtype=np.float64)[:3, :3]
        M = R_D @ np.swapaxes(np.asarray(T_ref, dtype=np.float64)[:, :3, :3], 1, 2) @ T_z[:, :3, :3]
        a = self.axis
        aMa = np.einsum("i,nij,j->n", a, M, a)
        A = np.trace(M, axis1=1, axis2=2) - aMa
        B = np.einsum("nij,ji->n", M, skew(a))
        return np.arctan2(B, A)

    def nearest(
        self, T_z: NDArray[np.float64], T_ref: NDArray[np.float64], W: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Map measurements to their group-equivalent pose nearest a reference.

        Parameters
        ----------
        T_z : ndarray, shape (N, 4, 4)
            Measured ``T_o2c``.
        T_ref : ndarray, shape (N, 4, 4)
            Reference poses (filter predictions).
        W : ndarray, shape (N, 6, 6) or (6, 6)
            Information matrix of the error ``[Log(R_ref^T R), t - t_ref]`` used to
            rank the discrete candidates (the continuous angle is closed form).

        Returns
        -------
        T_mapped : ndarray, shape (N, 4, 4)
        turned_deg : ndarray, shape (N,)
            Rotation angle between ``T_z`` and ``T_mapped`` (deg).
        """
        T_z = np.asarray(T_z, dtype=np.float64)
        T_ref = np.asarray(T_ref, dtype=np.float64)
        n = len(T_z)
        if self.trivial:
            return T_z.copy(), np.zeros(n)
        W = np.broadcast_to(W, (n, 6, 6))
        best = np.full(n, np.inf)
        out = T_z.copy()
        for D in self.discrete:
            cand = T_z @ D
            if self.axis is not None:
                cand = T_z @ self.continuous(self.axis_angle(T_z, T_ref, D)) @ D
            e = np.concatenate(
                [so3_log(np.swapaxes(T_ref[:, :3, :3], 1, 2) @ cand[:, :3, :3]), cand[:, :3, 3] - T_ref[:, :3, 3]], axis=1
            )
            d2 = np.einsum("ni,nij,nj->n", e, W, e)
            take = d2 < best - 1e-12
            best[take] = d2[take]
            out[take] = cand[take]
        turned = np.degrees(np.linalg.norm(so3_log(np.swapaxes(T_z[:, :3, :3], 1, 2) @ out[:, :3, :3]), axis=1))
        return out, turned

    def nearest_one(self, T_z: NDArray[np.float64], T_ref: NDArray[np.float64], W: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], float]:
        """:meth:`nearest` for one pose (the filter's per-frame hot path), same result.

        Parameters
        ----------
        T_z, T_ref : ndarray, shape (4, 4)
        W : ndarray, shape (6, 6)

        Returns
        -------
        T_mapped : ndarray, shape (4, 4)
        turned_deg : float
        """
        from dynopets.absolute.ekf import exp3, log3

        if self.trivial:
            return T_z, 0.0
        best, out = np.inf, T_z
        Rr_t = T_ref[:3, :3].T
        for D in self.discrete:
            cand = T_z @ D
            if self.axis is not None:
                a = self.axis
                M = D[:3, :3] @ Rr_t @ T_z[:3, :3]
                aMa = float(a @ M @ a)
                A = float(np.trace(M)) - aMa
                # B = tr(M [a]x) = sum_ij M_ij [a]x_ji
                B = float(a[0] * (M[1, 2] - M[2, 1]) + a[1] * (M[2, 0] - M[0, 2]) + a[2] * (M[0, 1] - M[1, 0]))
                R = exp3(np.arctan2(B, A) * a)
                C = np.eye(4)
                C[:3, :3], C[:3, 3] = R, self.offset - R @ self.offset
                cand = T_z @ C @ D
            e = np.concatenate([log3(Rr_t @ cand[:3, :3]), cand[:3, 3] - T_ref[:3, 3]])
            d2 = float(e @ W @ e)
            if d2 < best - 1e-12:
                best, out = d2, cand
        turned = float(np.degrees(np.linalg.norm(log3(T_z[:3, :3].T @ out[:3, :3]))))
        return out, turned

    def nearest_in_rotation(self, T_est: NDArray[np.float64], T_gt: NDArray[np.float64]) -> NDArray[np.float64]:
        """Each estimate's group element nearest the reference in rotation (translation only breaks ties).

        Parameters
        ----------
        T_est, T_gt : ndarray, shape (N, 4, 4)

        Returns
        -------
        T_mapped : ndarray, shape (N, 4, 4)
        """
        return self.nearest(T_est, T_gt, np.diag([1.0, 1.0, 1.0, 1e-6, 1e-6, 1e-6]))[0]

    def min_error(self, T_est: NDArray[np.float64], T_gt: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Symmetry-aware per-frame error of estimates against ground truth.

        Parameters
        ----------
        T_est, T_gt : ndarray, shape (N, 4, 4)

        Returns
        -------
        t_err_m : ndarray, shape (N,)
        r_err_deg : ndarray, shape (N,)
            Errors of the group element of ``T_est`` nearest ``T_gt`` in rotation.
        """
        T_m = self.nearest_in_rotation(T_est, T_gt)
        r = np.degrees(np.linalg.norm(so3_log(np.swapaxes(T_gt[:, :3, :3], 1, 2) @ T_m[:, :3, :3]), axis=1))
        return np.linalg.norm(T_m[:, :3, 3] - T_gt[:, :3, 3], axis=1), r

