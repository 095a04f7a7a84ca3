"""The visual odometry's per-frame features, computed on the process pool and streamed in frame order.

Features (depth registration, masked SIFT/ORB detection and description) are about half of the VO's
time and independent per frame; the frame pairs are matched in order by the caller with its one random
generator, so the relative motions are identical whichever number of workers computed the features
(tested). Each worker keeps its session and detector between frames.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

import cv2

from dynopets.calib.config import CalibParams
from dynopets.calib.depth_registration import register_depth
from dynopets.calib.vo import FrameFeatures, frame_features, make_detector
from dynopets.session.loader import Session

_WORKER: dict = {}  # in a worker: (session root, params JSON) -> (Session, detector)


def frame_vo_features(session: Session, params: CalibParams, j: int, detector: cv2.Feature2D) -> FrameFeatures:
    """Features of frame row ``j``: its depth registered to RGB, then :func:`~dynopets.calib.vo.frame_features`
    outside the object mask."""
    m = session.meta.sensor
    dc = register_depth(session.depth(j), session.K_depth, session.T_d2c, session.K_rgb, (m.rgb.height, m.rgb.width),
                        params.registration)
    return frame_features(session.rgb(j), dc, session.K_rgb, session.mask(j), params.vo, detector)


def _worker_features(root: str, params: CalibParams, j: int) -> FrameFeatures:
    key = (root, params.model_dump_json())
    state = _WORKER.get(key)
    if state is None:
        _WORKER.clear()
        state = _WORKER[key] = (Session(root), make_detector(params.vo))
    return frame_vo_features(state[0], params, j, state[1])


def feature_stream(session: Session, params: CalibParams, workers: int) -> Iterator[FrameFeatures]:
    """Features of every frame row in order, computed ``workers`` frames at a time on the process pool
    (:mod:`dynopets.io.procpool`), or in this process when ``workers <= 1``.

    Parameters
    ----------
    session : Session
    params : CalibParams
    workers : int

    Yields
    ------
    features : FrameFeatures
        Of rows 0, 1, ..., ``session.n_frames - 1``.
    """
    n = session.n_frames
    if workers <= 1:
        det = make_detector(params.vo)
        for j in range(n):
            yield frame_vo_features(session, params, j, det)
        return
    from dynopets.io.procpool import shared_pool

    pool = shared_pool(workers)
    ahead = 4 * workers  # frames in flight: a few per worker, so neither the workers nor the matching wait
    pending: deque = deque()
    for j in range(n):
        pending.append(pool.submit(_worker_features, str(session.root), params, j))
        if len(pending) > ahead:
            yield pending.popleft().result()
    while pending:
        yield pending.popleft().result()
