"""BOP scene export of one sequence (BOP-scenewise layout, ``bop_toolkit/docs/bop_datasets_format.md``).

``<root>/<split>/<scene_id:06d>/`` gets ``rgb/``, ``depth/`` (registered to the
RGB camera, uint16, ``depth_scale`` mm per unit), ``mask/`` and
``mask_visib/`` (``{im_id:06d}_{gt_id:06d}.png``), ``scene_camera.json``,
``scene_gt.json`` and ``scene_gt_info.json``. ``im_id`` is the frame index of
``frames.csv``; every frame is exported, frames without a valid annotation
have an empty annotation list (and are not test targets).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.calib.config import RegistrationParams
from dynopets.calib.depth_registration import register_depth
from dynopets.geometry.se3 import inv_T
from dynopets.io.atomic import atomic_dir
from dynopets.release.bop_json import camera_entry, gt_entry, write_bop_json
from dynopets.release.config import ReleaseParams
from dynopets.release.errors import ReleaseError
from dynopets.release.sequence import SequenceAnnotation
from dynopets.release.visibility import ModelRenderer, gt_info


@dataclass(frozen=True)
class SceneSummary:
    """What the release needs from an exported scene (targets, manifest).

    Attributes
    ----------
    scene_id : int
    obj_id : int
    im_ids : list of int
        Frames with an annotation.
    n_frames : int
    visib_fract : ndarray, shape (len(im_ids),)
    """

    scene_id: int
    obj_id: int
    im_ids: list[int]
    n_frames: int
    visib_fract: NDArray[np.float64]


_REG = RegistrationParams()  # the registration of the written depth/ (calib.registration defaults)


@contextlib.contextmanager
def progress_bar(total: int, label: str, enabled: bool) -> Iterator:
    """Yield an ``advance()`` callable; a rich progress bar when ``enabled``."""
    if not enabled:
        yield lambda: None
        return
    from rich.progress import Progress

    bar = Progress(transient=True)
    bar.start()
    task = bar.add_task(label, total=total)
    try:
        yield lambda: bar.advance(task)
    finally:
        bar.stop()


def _write_png(path: Path, img: NDArray, level: int) -> None:
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, level]):
        raise OSError(f"could not write {path}")


class _Writer:
    """PNG encoding on a few threads (OpenCV releases the GIL), with a bounded queue so memory stays flat."""

    def __init__(self, threads: int, level: int, max_pending: int = 24):
        self.level, self.max_pending = level, max_pending
        self.pool = ThreadPoolExecutor(threads) if threads > 0 else None
        self.pending: deque[Future] = deque()

    def png(self, path: Path, img: NDArray) -> None:
        if self.pool is None:
            _write_png(path, img, self.level)
            return
        self.pending.append(self.pool.submit(_write_png, path, img, self.level))
        while len(self.pending) > self.max_pending:
            self.pending.popleft().result()

    def close(self) -> None:
        """Wait for every write; re-raise the first failure."""
        try:
            while self.pending:
                self.pending.popleft().result()
        finally:
            if self.pool is not None:
                self.pool.shutdown(wait=True, cancel_futures=True)


def depth_to_bop(depth_c_m: NDArray, scale_mm: float) -> NDArray[np.uint16]:
    """Quantise RGB-camera depth (m) to BOP PNG units (``mm = value * scale_mm``), 0 = none.

    Depths beyond the uint16 range are dropped (0), not clipped to a wrong value.
    """
    q = np.rint(np.asarray(depth_c_m, dtype=np.float32) * np.float32(1000.0 / scale_mm))
    q[~(q <= 65535)] = 0  # also NaN
    return q.astype(np.uint16)


def export_bop_scene(
    seq: SequenceAnnotation,
    root: str | os.PathLike,
    scene_id: int,
    params: ReleaseParams,
    progress: bool = False,
) -> SceneSummary:
    """Write one sequence as a BOP scene (atomically: the scene folder appears complete or not at all).

    Parameters
    ----------
    seq : SequenceAnnotation
    root : path
        BOP dataset root (``<release>/bop``).
    scene_id : int
    params : ReleaseParams
    progress : bool
        Show a progress bar.

    Returns
    -------
    summary : SceneSummary
    """
    s = seq.sess
    renderer = ModelRenderer(seq.model)
    T_w2c = None
    if seq.T_c2m is not None and seq.T_c2m_valid.any():
        T_w2c = np.full_like(seq.T_c2m, np.nan)
        T_w2c[seq.T_c2m_valid] = inv_T(seq.T_c2m[seq.T_c2m_valid])
    acc = _Scene()
    dest = Path(root) / params.bop_split / f"{scene_id:06d}"
    with atomic_dir(dest) as tmp:
        for sub in ("rgb", "depth", "mask", "mask_visib"):
            (tmp / sub).mkdir()
        out = _Writer(params.io_threads, params.png_compression)
        try:
            with progress_bar(s.n_frames, f"BOP scene {scene_id} ({seq.seq_name})", progress) as advance:
                for i in range(s.n_frames):
                    _frame(seq, i, tmp, renderer, T_w2c, params, out, acc)
                    advance()
        finally:
            out.close()
        write_bop_json(tmp / "scene_camera.json", acc.cam)
        write_bop_json(tmp / "scene_gt.json", acc.gt)
        write_bop_json(tmp / "scene_gt_info.json", acc.info)
    return SceneSummary(scene_id, seq.model.obj_id, acc.im_ids, s.n_frames, np.asarray(acc.fracs, dtype=np.float64))


@dataclass
class _Scene:
    """Per-scene accumulators (JSON contents, annotated image ids, visible fractions)."""

    cam: dict = field(default_factory=dict)
    gt: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    im_ids: list = field(default_factory=list)
    fracs: list = field(default_factory=list)


def _frame(seq: SequenceAnnotation, i: int, tmp: Path, renderer: ModelRenderer, T_w2c: NDArray | None,
           params: ReleaseParams, out: _Writer, acc: _Scene) -> None:
    """Export row ``i`` of the session: RGB, registered depth, camera entry, annotation, info, masks."""
    s = seq.sess
    K, scale = s.K_rgb, params.bop_depth_scale_mm
    im = int(s.frame_ids[i])
    src = s.rgb_path(i)
    if params.rgb_copy:
        if not src.exists():
            raise ReleaseError(f"{src}: frame {im}: RGB image missing; re-export the frame or drop it from frames.csv")
        shutil.copyfile(src, tmp / "rgb" / f"{im:06d}{src.suffix.lower()}")
    else:
        out.png(tmp / "rgb" / f"{im:06d}.png", cv2.cvtColor(s.rgb(i), cv2.COLOR_RGB2BGR))
    rgb = s.meta.sensor.rgb
    depth_d = s.depth(i)
    q = depth_to_bop(register_depth(depth_d, s.K_depth, s.T_d2c, K, (rgb.height, rgb.width)), scale)
    out.png(tmp / "depth" / f"{im:06d}.png", q)
    has_cam = T_w2c is not None and bool(seq.T_c2m_valid[i])
    acc.cam[im] = camera_entry(K, scale, T_w2c[i] if has_cam else None)
    if not seq.valid[i]:
        acc.gt[im], acc.info[im] = [], []
        return
    qv, cam = q, None
    if params.visib_method == "hysteresis":
        if params.visib_bleed_filter != _REG.bleed_filter:  # the z-buffered samples, edge bands kept
            reg = _REG.model_copy(update={"bleed_filter": params.visib_bleed_filter})
            qv = depth_to_bop(register_depth(depth_d, s.K_depth, s.T_d2c, K, (rgb.height, rgb.width), reg), scale)
        cam = (np.asarray(depth_d, np.float64) * 1000.0, s.K_depth, s.T_d2c)
    g = gt_info(renderer, seq.T_o2c[i], K, qv, params, depth_unit_mm=scale, depth_camera=cam)
    acc.gt[im] = [gt_entry(seq.T_o2c[i], seq.model.obj_id)]
    acc.info[im] = [g.info]
    out.png(tmp / "mask" / f"{im:06d}_000000.png", g.mask.astype(np.uint8) * 255)
    out.png(tmp / "mask_visib" / f"{im:06d}_000000.png", g.mask_visib.astype(np.uint8) * 255)
    acc.im_ids.append(im)
    acc.fracs.append(g.info["visib_fract"])


def bop_test_targets(summaries: list[SceneSummary]) -> list[dict[str, int]]:
    """BOP19 test targets: one ``{scene_id, im_id, obj_id, inst_count}`` per annotated image, sorted."""
    out = []
    for sm in sorted(summaries, key=lambda x: x.scene_id):
        out += [{"im_id": im, "inst_count": 1, "obj_id": sm.obj_id, "scene_id": sm.scene_id} for im in sm.im_ids]
    return out
