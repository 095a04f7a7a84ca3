"""Relative edges of a session: tracks + registered depth -> consecutive and skip edges.

Frames are processed in order with a sliding window of ``max(skips) + 1`` back-projected frames, so
memory does not grow with the session length. Edge ``(i, j)`` for ``j - i`` in ``[1] + skips``
(rows of ``frames.csv``); the stored ``i, j`` are the frame ``index`` values.
"""

from __future__ import annotations

import logging
import zlib
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.calib.depth_registration import register_depth
from dynopets.relative.backproject import backproject, track_covariance
from dynopets.relative.config import RelativeParams
from dynopets.relative.edges import RelativeEdges
from dynopets.relative.errors import RelativeError
from dynopets.relative.correlation import fit_theta, sandwich_information
from dynopets.relative.solve import EdgeResult, FrameObs, solve_edge
from dynopets.relative.tracks import Tracks
from dynopets.session.loader import Session

log = logging.getLogger(__name__)


def session_seed(root_seed: int, session_name: str) -> list[int]:
    """Seed sequence for a session: the root seed of ``params.yaml`` and a hash of the session name."""
    return [int(root_seed) & 0xFFFFFFFF, zlib.crc32(session_name.encode("utf-8"))]


def _seed_base(seed: list[int] | int) -> list[int]:
    """Base of every edge's RANSAC seed ``[*base, i, j]``."""
    return [seed] if isinstance(seed, int) else list(seed)


def object_extent_m(session: Session) -> float | None:
    """Diagonal of the raw scan's bounding box (m), or None if the session has no readable scan."""
    path = session.scan_path
    if path is None or not path.exists():
        return None
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    v = np.asarray(mesh.vertices)
    if len(v) < 2:
        return None
    return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)) * session.scan_unit_to_m)


def observe(
    row: int,
    tracks: Tracks,
    depth_c: NDArray,
    K: NDArray,
    mask: NDArray[np.bool_] | None,
    params: RelativeParams,
    depth_band_m: float | None = None,
    gray: NDArray[np.uint8] | None = None,
) -> FrameObs:
    """Back-project the tracks visible in one frame.

    Parameters
    ----------
    row : int
        Row of ``frames.csv``.
    tracks : Tracks
    depth_c : ndarray, shape (H, W)
        Depth registered in the RGB camera (m).
    K : ndarray, shape (3, 3)
        RGB intrinsics.
    mask : ndarray of bool, shape (H, W), or None
        Object mask; tracks outside it (dilated by ``mask_dilate_px``) are not used in this frame.
        An empty mask (a failed segmentation) filters nothing.
    params : RelativeParams
    depth_band_m : float, optional
        Object depth band: a point deeper or nearer than ``depth_band_m`` from the frame's 20th
        percentile track depth is rejected (background seen through holes of the registered depth,
        which otherwise forms a competing rigid motion: the camera's). Default ``params.depth_band_m``.
    gray : ndarray, shape (H, W), uint8, optional
        The frame's grey image: if given, track covariances follow the structure-tensor model
        (:func:`dynopets.relative.backproject.track_covariance`), else ``noise.track_px``.

    Returns
    -------
    obs : FrameObs
    """
    ids = np.nonzero(tracks.visible[row])[0].astype(np.int64)
    uv = tracks.xy[row, ids].astype(np.float64)
    if params.use_mask and mask is not None and mask.any() and len(ids):
        m = mask.astype(np.uint8)
        if params.mask_dilate_px > 0:
            r = params.mask_dilate_px
            m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        H, W = m.shape
        xi = np.clip(np.rint(uv[:, 0]).astype(int), 0, W - 1)
        yi = np.clip(np.rint(uv[:, 1]).astype(int), 0, H - 1)
        keep = m[yi, xi] > 0
        ids, uv = ids[keep], uv[keep]
    cov_uv = None if gray is None else track_covariance(gray, uv, params)
    X, S, ok = backproject(uv, depth_c, K, params, cov_uv)
    band = params.depth_band_m if depth_band_m is None else depth_band_m
    if ok.sum() >= 5:
        z_ref = np.quantile(X[ok, 2], 0.2)
        ok &= np.abs(np.nan_to_num(X[:, 2], nan=np.inf) - z_ref) <= band
    return FrameObs(row=row, ids=ids[ok], X=X[ok], S=S[ok], uv=uv[ok])


@dataclass
class BuildResult:
    """Edges plus per-edge diagnostics.

    Attributes
    ----------
    edges : RelativeEdges
    results : list of EdgeResult
        Same order as the edges.
    rows : ndarray, shape (E, 2)
        ``frames.csv`` rows of each edge.
    n_points : ndarray, shape (T,)
        Tracks with valid depth per frame.
    correlation : ndarray
        Fitted error-correlation weights ``theta`` (independent part, then one per
        ``corr_lengths_px``); see :mod:`dynopets.relative.correlation`.
    """

    edges: RelativeEdges
    results: list[EdgeResult]
    rows: NDArray[np.int64]
    n_points: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    correlation: NDArray[np.float64] = field(default_factory=lambda: np.array([1.0]))

    def reason_counts(self) -> Counter:
        """Rejections by reason code."""
        return Counter(r.split(":")[0] for r in self.edges.reason if r)


def apply_correlation(results: list[EdgeResult], params: RelativeParams) -> NDArray:
    """Fit the session's error correlation and replace the information of the accepted edges.

    Pools :class:`~dynopets.relative.correlation.CorrelationMoments` over all accepted edges, fits
    ``theta`` (:func:`~dynopets.relative.correlation.fit_theta`) and sets ``info = A B^-1 A`` per edge
    (:func:`~dynopets.relative.correlation.sandwich_information`).

    Returns
    -------
    theta : ndarray
        Independent part and the weight of each correlation length (``corr_lengths_px``).
    """
    ms = [r.moments for r in results if not r.reason and r.moments is not None]
    if not ms:
        return np.array([1.0])
    theta = fit_theta(ms)
    log.info("error correlation: theta = %s for lengths %s px", np.round(theta, 4).tolist(), list(params.corr_lengths_px))
    for r in results:
        if not r.reason and r.moments is not None:
            r.info = sandwich_information(r.moments, theta)
    return theta


def edge_steps(params: RelativeParams) -> list[int]:
    """Row offsets of the edges ending at each row: 1 (consecutive) and the skips, ascending."""
    return sorted({1, *[int(k) for k in params.skips if int(k) >= 1]})


def edge_loop(
    obs_fn: Callable[[int], FrameObs],
    frame_ids: NDArray[np.int64],
    times: NDArray[np.float64],
    params: RelativeParams,
    base: list[int],
    lo: int = 0,
    hi: int | None = None,
    progress: bool = False,
) -> tuple[list[EdgeResult], list[tuple[int, int]], NDArray[np.int64]]:
    """Solve the edges ending at rows ``lo <= j < hi`` (rows ``lo - max skip`` on are observed).

    Returns
    -------
    results : list of EdgeResult
    rows : list of (i_row, j_row)
    n_points : ndarray, shape (hi - lo,)
        Back-projected tracks per row ``j``.
    """
    T = len(frame_ids)
    hi = T if hi is None else hi
    steps = edge_steps(params)
    window: deque[FrameObs] = deque(maxlen=steps[-1] + 1)
    for r in range(max(0, lo - steps[-1]), lo):
        window.append(obs_fn(r))
    results: list[EdgeResult] = []
    rows: list[tuple[int, int]] = []
    n_points = np.zeros(hi - lo, np.int64)
    it = range(lo, hi)
    if progress:
        from rich.progress import track as rich_track

        it = rich_track(it, description="relative edges", transient=True)
    for jrow in it:
        ob = obs_fn(jrow)
        n_points[jrow - lo] = len(ob.ids)
        window.append(ob)
        for k in steps:
            if jrow - k < 0:
                continue
            a = window[-1 - k]
            i_id, j_id = int(frame_ids[jrow - k]), int(frame_ids[jrow])
            rng = np.random.default_rng([*base, i_id, j_id])
            res = solve_edge(a, ob, float(times[jrow] - times[jrow - k]), params, rng)
            if res.reason:
                log.info("edge (%d, %d) rejected: %s", i_id, j_id, res.reason)
            results.append(res)
            rows.append((jrow - k, jrow))
    return results, rows, n_points


def finish_edges(
    results: list[EdgeResult],
    rows: list[tuple[int, int]],
    n_points: NDArray[np.int64],
    frame_ids: NDArray[np.int64],
    params: RelativeParams,
    require_accepted: bool = True,
) -> BuildResult:
    """Session-level error correlation, information and checks over all solved edges."""
    T = len(frame_ids)
    if T > 0 and n_points.max(initial=0) == 0:
        raise RelativeError(
            "no valid depth under any track in any frame: check that the depth images are non-empty, that "
            "tracks lie on the object (image size, --src-size) and the depth_min_m/depth_max_m parameters"
        )
    corr = apply_correlation(results, params)
    rows_a = np.asarray(rows, np.int64).reshape(-1, 2)
    E = len(results)
    edges = RelativeEdges(
        i=frame_ids[rows_a[:, 0]].astype(np.int64) if E else np.zeros(0, np.int64),
        j=frame_ids[rows_a[:, 1]].astype(np.int64) if E else np.zeros(0, np.int64),
        Z=np.array([r.Z for r in results]).reshape(E, 4, 4),
        info=np.array([r.info for r in results]).reshape(E, 6, 6),
        n_inliers=np.array([r.n_inliers for r in results], np.int64),
        rmse=np.array([r.rmse for r in results], np.float64),
        reason=[r.reason for r in results],
    )
    out = BuildResult(edges=edges, results=results, rows=rows_a, n_points=n_points, correlation=corr)
    counts = out.reason_counts()
    if counts:
        log.warning("%d of %d edges rejected: %s", sum(counts.values()), E, dict(counts))
    if require_accepted and (E == 0 or not edges.accepted.any()):
        examples = "; ".join(f"({i}, {j}) {r}" for i, j, r in list(zip(edges.i, edges.j, edges.reason))[:5])
        raise RelativeError(
            f"all {E} relative edges were rejected ({dict(counts) or 'no frame pairs'}); e.g. {examples}. "
            "Check the tracks (do they lie on the object?), the depth, and the relative.* thresholds in params.yaml"
        )
    return out


def build_edges_from_obs(
    obs_fn: Callable[[int], FrameObs],
    frame_ids: NDArray[np.int64],
    times: NDArray[np.float64],
    params: RelativeParams,
    seed: list[int] | int = 0,
    progress: bool = False,
    require_accepted: bool = True,
) -> BuildResult:
    """Edges from a frame-observation source (the session-independent core of :func:`build_edges`).

    Parameters
    ----------
    obs_fn : callable
        ``obs_fn(row) -> FrameObs``; called once per row, in order.
    frame_ids : ndarray, shape (T,)
        Frame ``index`` of each row.
    times : ndarray, shape (T,)
        Device timestamps (s).
    params : RelativeParams
    seed : int or list of int
        Base of each edge's RANSAC seed ``[*seed, i, j]`` (order-independent, reproducible).
    progress : bool
    require_accepted : bool
        Raise :class:`RelativeError` when every edge is rejected.

    Returns
    -------
    result : BuildResult
    """
    results, rows, n_points = edge_loop(obs_fn, frame_ids, times, params, _seed_base(seed), progress=progress)
    return finish_edges(results, rows, n_points, frame_ids, params, require_accepted)


def build_edges(
    session: Session,
    tracks: Tracks,
    params: RelativeParams,
    seed: list[int] | int = 0,
    progress: bool = False,
    depth_fn: Callable[[int], NDArray] | None = None,
    require_accepted: bool = True,
) -> BuildResult:
    """Relative edges of a session from its tracks and depth.

    Parameters
    ----------
    session : Session
    tracks : Tracks
        One row per ``frames.csv`` row, in RGB pixels of this session.
    params : RelativeParams
    seed : int or list of int
        See :func:`session_seed`.
    progress : bool
    depth_fn : callable, optional
        ``depth_fn(row) -> depth in the RGB camera (m)``; default: the session's depth registered with
        :func:`dynopets.calib.depth_registration.register_depth` in the region the row's tracks can read
        (:func:`track_depth_reach`; the same values there as the full warp).
    require_accepted : bool

    Returns
    -------
    result : BuildResult
    """
    W, H = session.meta.sensor.rgb.width, session.meta.sensor.rgb.height
    tracks.validate("tracks", n_frames=session.n_frames)
    if tracks.image_size not in ((0, 0), (W, H)):
        raise RelativeError(
            f"tracks refer to a {tracks.image_size[0]}x{tracks.image_size[1]} image but the session RGB is {W}x{H}; "
            "import them with `dynopets relative import ... --src-size W H`"
        )
    if tracks.frame_index is not None and not np.array_equal(tracks.frame_index, session.frame_ids):
        bad = int(np.argmax(tracks.frame_index != session.frame_ids))
        raise RelativeError(
            f"tracks row {bad} is frame {int(tracks.frame_index[bad])} but frames.csv row {bad} is frame "
            f"{int(session.frame_ids[bad])}; the tracks were made for other frames (re-run the tracker)"
        )
    extent = object_extent_m(session)
    if depth_fn is None and params.workers > 1 and session.n_frames >= 2 * params.min_rows_per_worker:
        from dynopets.relative.parallel import parallel_edge_loop

        results, rows, n_points = parallel_edge_loop(session.root, tracks, params, _seed_base(seed), extent, params.workers,
                                                     frames=session.frames_dir)
        return finish_edges(results, rows, n_points, session.frame_ids, params, require_accepted)
    obs_fn = session_obs_fn(session, tracks, params, extent, depth_fn)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):  # as in the pool's workers: the same rounding either way
        return build_edges_from_obs(obs_fn, session.frame_ids, session.timestamps, params, seed, progress, require_accepted)


def track_depth_reach(params: RelativeParams) -> int:
    """Pixels around a track position that :func:`observe` may read in the registered depth.

    The plane fit, valid count and discontinuity windows around the rounded position (half
    ``max(depth_window_px, disc_window_px) // 2``), plus one for the rounding and the bilinear sampler.
    """
    return max(params.depth_window_px, params.disc_window_px) // 2 + 2


def session_obs_fn(
    session: Session,
    tracks: Tracks,
    params: RelativeParams,
    extent: float | None,
    depth_fn: Callable[[int], NDArray] | None = None,
) -> Callable[[int], FrameObs]:
    """``obs_fn(row) -> FrameObs`` of a session: registered depth under the tracks, mask, depth band."""
    W, H = session.meta.sensor.rgb.width, session.meta.sensor.rgb.height
    K = session.K_rgb
    if depth_fn is None:
        Kd, T_d2c = session.K_depth, session.T_d2c
        reach = track_depth_reach(params)

        def depth_fn(row: int) -> NDArray:
            # only the depth around this row's tracks is ever sampled: warp that region (exactly), 0 elsewhere
            xy = tracks.xy[row, tracks.visible[row]]
            xy = xy[np.isfinite(xy).all(axis=1)]
            if len(xy) == 0:
                return np.zeros((H, W), np.float32)
            lo, hi = np.floor(xy.min(axis=0)).astype(int) - reach, np.ceil(xy.max(axis=0)).astype(int) + reach + 1
            return register_depth(session.depth(row), Kd, T_d2c, K, (H, W), roi=(lo[0], lo[1], hi[0], hi[1]))

    band = params.depth_band_m if extent is None else params.depth_band_factor * extent
    st = params.noise.structure_tensor
    use_st = st == "always" or (st == "builtin" and tracks.source == "builtin-lk")

    def obs_fn(row: int) -> FrameObs:
        gray = cv2.cvtColor(session.rgb(row), cv2.COLOR_RGB2GRAY) if use_st else None
        return observe(row, tracks, depth_fn(row), K, session.mask(row), params, band, gray)

    return obs_fn
