"""File-level fusion: read the inputs, fuse, write the artifacts (what ``dynopets fuse`` and the flow call)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING
from pathlib import Path

import numpy as np

from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.fusion.config import FusionParams
from dynopets.fusion.fuse import FusionResult, fuse
from dynopets.fusion.inputs import box_from_model, read_absolute
from dynopets.fusion.outputs import file_sha256, write_outputs
from dynopets.fusion.overrides import load_overrides
from dynopets.fusion.residuals import box_corners
from dynopets.fusion.errors import FusionError
from dynopets.relative.edges import RelativeEdges

if TYPE_CHECKING:
    from dynopets.session.loader import Session

OVERRIDES_FILE = "overrides.yaml"

PathLike = str | os.PathLike


def fuse_files(
    abs_path: PathLike, out: PathLike, params: FusionParams, edges_path: PathLike | None = None,
    flags_path: PathLike | None = None, session: PathLike | Session | None = None, overrides_path: PathLike | None = None,
    model: PathLike | None = None, box_size: tuple[float, float, float] | None = None, use_mask_flags: bool = True,
    progress: bool = False, symmetry: PathLike | None = None, obj_id: int | None = None,
) -> tuple[FusionResult, dict[str, Path]]:
    """Fuse from files and write ``fused_T_o2c.tum``, ``fusion_frames.csv``, ``fusion_cov.npz``, ``fusion_report.json``.

    Parameters
    ----------
    abs_path : path
        Refined absolute poses (npz or TUM, see :mod:`dynopets.fusion.inputs`).
    out : path
        Output folder.
    params : FusionParams
    edges_path : path, optional
        :class:`RelativeEdges` npz.
    flags_path : path, optional
        Smoother flags (CSV or JSON).
    session : path or Session, optional
        Session folder: RGB intrinsics, frame table, ``masks/flags.json`` and, when
        ``overrides_path`` is None, ``SESSION/overrides.yaml`` if it exists.
    overrides_path : path, optional
    model : path, optional
        Canonical mesh (frame o, metres) whose tight box drives the box criterion; with ``session``
        (and ``params.anchors.enabled``) also the depth anchors' registration target.
    box_size : (float, float, float), optional
        Box sizes (m), centred at the origin, instead of ``model``.
    use_mask_flags : bool
    progress : bool
    symmetry : path, optional
        BOP ``models_info.json`` with the object's symmetries (``obj_id``: its key; default
        the only entry). A continuous symmetry aligns the priors to the edges (:func:`fuse`).

    Returns
    -------
    result : FusionResult
    paths : dict
        Artifact name -> path.

    Raises
    ------
    FusionError, EdgeError, SessionError
        Bad input, named.
    """
    K = frames = mflags = None
    if session is not None:
        from dynopets.masks.flags import read_mask_flags
        from dynopets.session.loader import as_session

        s = session = as_session(session)
        K, frames = s.K_rgb, (s.frame_ids, s.timestamps)
        if use_mask_flags:
            mflags = read_mask_flags(s)
        if overrides_path is None and (s.root / OVERRIDES_FILE).exists():
            overrides_path = s.root / OVERRIDES_FILE
    ap = read_absolute(abs_path, flags_path, frames)
    edges = RelativeEdges.load(edges_path) if edges_path is not None else None
    corners = None
    if model is not None:
        corners = box_from_model(model)
    elif box_size is not None:
        size = np.asarray(box_size, dtype=np.float64)
        if size.shape != (3,) or not (size > 0).all():
            raise FusionError(f"box size must be three positive lengths in metres, got {box_size}")
        corners = box_corners(size / 2)
    ov = load_overrides(overrides_path) if overrides_path is not None else None
    sym = None
    if symmetry is not None:
        sym = SymmetryGroup.from_models_info(symmetry, obj_id)
    anchors = None
    if params.anchors.enabled and session is not None and model is not None:
        from dynopets.fusion.anchors import DepthAnchors

        anchors = DepthAnchors(session, model, params.anchors)
    res = fuse(ap, edges, params, K=K, box_corners_o=corners, overrides=ov, mask_flags=mflags, progress=progress, sym=sym,
               anchors=anchors)
    # file names and contents, not locations: the report is byte-identical wherever the inputs live
    inputs = {"abs": {"path": Path(abs_path).name, "sha256": file_sha256(abs_path)}}
    for name, f in (("flags", flags_path), ("edges", edges_path), ("model", model), ("overrides", overrides_path),
                    ("symmetry", symmetry)):
        if f is not None:
            inputs[name] = {"path": Path(f).name, "sha256": file_sha256(f)}
    if box_size is not None:
        inputs["box_size_m"] = [float(x) for x in box_size]
    return res, write_outputs(out, res, params, inputs)
