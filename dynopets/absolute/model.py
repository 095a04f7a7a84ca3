"""The canonical CAD model as a registration target: surface samples with normals and colours.

Points are drawn area-uniformly on the mesh with :func:`numpy.random.default_rng`
(barycentric sampling ``(1 - sqrt(r1), sqrt(r1) (1 - r2), sqrt(r1) r2)``,
Osada et al., "Shape distributions", 2002), then thinned on a voxel grid so
the density matches the scene clouds. Colours come from the texture (bilinear,
OBJ ``v`` up) or the vertex colours. For coloured ICP every point also gets the
colour gradient in its tangent plane (Park, Zhou, Koltun, "Colored point cloud
registration revisited", ICCV 2017, eq. 10), fitted by least squares over its
neighbours.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from dynopets.absolute.errors import AbsoluteError

Array = NDArray[np.float64]


@dataclass
class ModelCloud:
    """Registration target in the object frame ``o`` (metres).

    Attributes
    ----------
    points, normals : ndarray, shape (M, 3)
        Unit outward normals.
    colors : ndarray, shape (M,) or None
        Intensity in [0, 1] (None: untextured).
    rgb : ndarray, shape (M, 3) or None
        Colour in [0, 1].
    grad : ndarray, shape (M, 3) or None
        Intensity gradient in the tangent plane (1/m).
    diameter : float
        Twice the largest distance from the centroid (m), an upper bound of the diameter.
    tree : cKDTree
    grid_cell, grid_margin : float
        Nearest-neighbour lookup grid: cell size and margin around the model (m).
    cache : dict
        Derived data computed on first use (e.g. FPFH descriptors).
    """

    points: Array
    normals: Array
    colors: Array | None
    rgb: Array | None
    grad: Array | None
    diameter: float
    tree: cKDTree
    grid_cell: float = 0.002
    grid_margin: float = 0.03
    cache: dict = field(default_factory=dict)

    def nearest(self, x: Array, max_dist: float) -> tuple[Array, NDArray[np.int64]]:
        """Nearest model point of each query, via a voxel lookup grid.

        The grid (cell ``grid_cell`` m, margin ``grid_margin`` m around the model) stores
        the model point nearest each cell centre, so a lookup is O(1); the chosen point
        is the true nearest neighbour up to half a cell diagonal. Cells are filled (by a
        KD-tree query of their centre) the first time a query falls in them, so only the
        few cells near the observed surfaces are ever computed. Concurrent callers may
        fill the same cell twice, with the same value.

        Parameters
        ----------
        x : ndarray, shape (N, 3)
            Points in frame ``o``.
        max_dist : float
            Correspondences farther than this get distance ``inf``.

        Returns
        -------
        dist : ndarray, shape (N,)
        idx : ndarray of int, shape (N,)
            Model point index (valid where ``dist`` is finite).
        """
        g = self.cache.get("grid")
        if g is None:
            g = self.cache["grid"] = _build_grid(self.points, self.grid_cell, self.grid_margin)
        lo, shape, table = g
        ijk = np.floor((x - lo) / self.grid_cell).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < shape), axis=1)
        idx = np.zeros(len(x), np.int64)
        flat = (ijk[inside, 0] * shape[1] + ijk[inside, 1]) * shape[2] + ijk[inside, 2]
        got = table[flat]
        miss = got < 0
        if miss.any():  # cells met for the first time: the model point nearest their centre (filled once, lazily)
            cells = np.unique(flat[miss])
            k, rem = np.divmod(cells, shape[2])
            i, j = np.divmod(k, shape[1])
            _, nn = self.tree.query(lo + (np.stack([i, j, rem], axis=1) + 0.5) * self.grid_cell)
            table[cells] = nn
            got = table[flat]
        idx[inside] = got
        dist = np.full(len(x), np.inf)
        dist[inside] = np.linalg.norm(x[inside] - self.points[idx[inside]], axis=1)
        dist[dist > max_dist] = np.inf
        return dist, idx

    @property
    def textured(self) -> bool:
        """Whether intensity varies enough for coloured ICP."""
        return self.colors is not None and float(np.std(self.colors)) > 0.03


def intensity(rgb: NDArray) -> Array:
    """Luma of RGB values in [0, 1] (ITU-R BT.601 weights)."""
    return np.asarray(rgb, dtype=np.float64) @ np.array([0.299, 0.587, 0.114])


def _texture_lookup(tex: NDArray, uv: Array) -> Array:
    h, w = tex.shape[:2]
    x = np.clip(uv[:, 0] % 1.0 * (w - 1), 0, w - 1)
    y = np.clip((1.0 - uv[:, 1] % 1.0) * (h - 1), 0, h - 1)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    t = tex[..., :3] if tex.ndim == 3 else np.repeat(tex[..., None], 3, axis=2)
    g = lambda yy, xx: t[yy, xx].astype(np.float64) / 255.0  # noqa: E731  (gather first, convert after)
    return g(y0, x0) * (1 - fx) * (1 - fy) + g(y0, x1) * fx * (1 - fy) + g(y1, x0) * (1 - fx) * fy + g(y1, x1) * fx * fy


def voxel_thin(points: Array, voxel: float) -> NDArray[np.int64]:
    """Indices of one point per occupied voxel (the first in input order), sorted."""
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def color_gradients(points: Array, normals: Array, colors: Array, tree: cKDTree, k: int = 10) -> Array:
    """Tangent-plane intensity gradients (Park et al. 2017, eq. 10), shape (M, 3).

    For point ``i`` with neighbours ``j``: least squares ``d_i . P_i (p_j - p_i) = C_j - C_i``
    with the constraint ``d_i . n_i = 0`` (``P_i`` projects on the tangent plane), solved
    for all points at once through the 3x3 normal equations.
    """
    _, nb = tree.query(points, k=k)
    P = np.eye(3)[None] - normals[:, :, None] * normals[:, None, :]
    D = np.einsum("nij,nkj->nki", P, points[nb[:, 1:]] - points[:, None])
    c = colors[nb[:, 1:]] - colors[:, None]
    A = np.concatenate([D, normals[:, None, :]], axis=1)
    b = np.concatenate([c, np.zeros((len(points), 1))], axis=1)
    AtA = np.swapaxes(A, 1, 2) @ A + 1e-9 * np.eye(3)
    return np.linalg.solve(AtA, np.einsum("nki,nk->ni", A, b)[..., None])[..., 0]


def _build_grid(points: Array, cell: float, margin: float):
    """Empty lookup grid over the model's box plus ``margin``: origin, shape, table (-1 = not yet filled)."""
    lo = points.min(axis=0) - margin
    shape = np.ceil((points.max(axis=0) + margin - lo) / cell).astype(np.int64) + 1
    return lo, shape, np.full(int(np.prod(shape)), -1, np.int32)


def load_model_cloud(
    path: str | os.PathLike, n_points: int, voxel: float, seed: int, grid_cell: float = 0.002, grid_margin: float = 0.03
) -> ModelCloud:
    """Sample a registration target from a mesh in frame ``o`` (metres).

    Parameters
    ----------
    path : path
        OBJ (with texture) or PLY (vertex colours) mesh.
    n_points : int
        Raw samples before voxel thinning.
    voxel : float
        Thinning voxel (m).
    seed : int
    grid_cell, grid_margin : float
        Nearest-neighbour lookup grid (see :meth:`ModelCloud.nearest`).

    Returns
    -------
    model : ModelCloud
    """
    import open3d as o3d

    path = Path(path)
    if not path.exists():
        raise AbsoluteError(f"{path}: model mesh not found (the canonical CAD model, frame o, metres)")
    mesh = o3d.io.read_triangle_mesh(str(path), enable_post_processing=True)
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.triangles, dtype=np.int64)
    if len(F) == 0 or not np.isfinite(V).all():
        raise AbsoluteError(f"{path}: mesh has no triangles or NaN vertices")
    ext = np.ptp(V, axis=0).max()
    if ext > 5.0:
        raise AbsoluteError(f"{path}: model is {ext:.1f} units across; it must be in metres (convert mm with the CAD stage)")
    tri = V[F]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    rng = np.random.default_rng(seed)
    fi = rng.choice(len(F), size=n_points, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n_points)), rng.random(n_points)
    bc = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)
    pts = np.einsum("ni,nij->nj", bc, tri[fi])
    nrm = cr[fi] / np.maximum(np.linalg.norm(cr[fi], axis=1, keepdims=True), 1e-18)
    rgb = None
    uvs = np.asarray(mesh.triangle_uvs, dtype=np.float64)
    if mesh.has_textures() and len(uvs) == 3 * len(F):
        mat = np.asarray(mesh.triangle_material_ids) if mesh.has_triangle_material_ids() else np.zeros(len(F), int)
        uv = np.einsum("ni,nij->nj", bc, uvs.reshape(-1, 3, 2)[fi])
        rgb = np.zeros((n_points, 3))
        for m, tex in enumerate(mesh.textures):
            sel = mat[fi] == m
            img = np.asarray(tex)
            if sel.any() and img.size:
                rgb[sel] = _texture_lookup(img, uv[sel])
    elif mesh.has_vertex_colors():
        vc = np.asarray(mesh.vertex_colors, dtype=np.float64)
        rgb = np.einsum("ni,nij->nj", bc, vc[F][fi])
    keep = voxel_thin(pts, voxel)
    pts, nrm = pts[keep], nrm[keep]
    rgb = None if rgb is None else rgb[keep]
    col = None if rgb is None else intensity(rgb)
    c = pts.mean(axis=0)
    tree = cKDTree(pts)
    grad = color_gradients(pts, nrm, col, tree) if col is not None else None
    far = pts[np.argmax(np.linalg.norm(pts - c, axis=1))]
    diameter = float(2 * np.linalg.norm(far - c))
    return ModelCloud(pts, nrm, col, rgb, grad, diameter, tree, grid_cell, grid_margin)
