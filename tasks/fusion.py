"""Fusion task: the pose graph over absolute priors and relative edges."""

from __future__ import annotations

from pathlib import Path

from dynopets.fusion.config import FusionParams
from tasks.cache import stage_task


@stage_task("fuse", version="8")
def fuse_stage(out: Path, session: Path, refined: Path, edges: Path, model: Path, obj_id: int, params: FusionParams,
               frames: Path | None = None) -> None:
    """Fuse; writes ``fusion/`` (fused TUM, per-frame weights and flags, covariances, report).

    The session's ``overrides.yaml`` (manual down-weighting), if present, is applied
    and recorded; it is part of the session's contents, hence of the cache key.
    ``frames``: the check stage folder (its frame cache, if any, replaces PNG decoding).
    """
    from dynopets.fusion.run import fuse_files
    from dynopets.session import Session

    fuse_files(
        refined / "refined" / "refined.npz",
        out / "fusion",
        params,
        edges_path=edges / "edges.npz",
        session=Session(session, frames=frames),
        model=model / "model" / "model.obj",
        symmetry=model / "model" / "models_info.json",
        obj_id=obj_id,
    )
