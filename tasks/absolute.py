"""Absolute-pose tasks: import or estimate, then the EKF + RTS smoother."""

from __future__ import annotations

import json
from pathlib import Path

from dynopets.absolute.config import AbsoluteParams
from tasks.cache import stage_task


@stage_task("absolute", version="1")
def absolute_stage(out: Path, session: Path, source: str, model: Path | None, params: AbsoluteParams) -> None:
    """Raw absolute estimates ``raw.npz`` from FoundationPose output or the built-in estimator.

    ``source`` is ``foundationpose`` or ``builtin``; ``model`` is the CAD stage folder.
    """
    from dynopets.absolute.estimates import AbsoluteEstimates  # noqa: F401
    from dynopets.session import Session

    s = Session(session)
    warnings: list[str] = []
    if source == "foundationpose":
        from dynopets.absolute.importers import import_foundationpose

        assert s.meta.estimates.foundationpose is not None
        est, warnings = import_foundationpose(s.root / s.meta.estimates.foundationpose, s.frame_ids, s.timestamps, params.imports)
    else:
        from dynopets.absolute.estimator import estimate_session

        assert model is not None
        est = estimate_session(session, model / "model" / "model.obj", params.estimator)
    est.save(out / "raw.npz")
    (out / "absolute.json").write_text(json.dumps({"source": source, "warnings": warnings}, indent=2) + "\n")


@stage_task("smooth", version="6")
def smooth_stage(out: Path, session: Path, raw: Path, model: Path | None, obj_id: int, params: AbsoluteParams,
                 frames: Path | None = None) -> None:
    """Depth check, then outlier-gated, symmetry-aware smoothing; writes ``refined/`` (and ``refined/depth_check.csv``).

    ``frames``: the check stage folder (its frame cache, if any, replaces PNG decoding).
    """
    from dynopets.absolute.depthcheck import smooth_with_depth_check
    from dynopets.absolute.estimates import AbsoluteEstimates
    from dynopets.absolute.outputs import write_result
    from dynopets.absolute.symmetry import SymmetryGroup
    from dynopets.session import Session

    est = AbsoluteEstimates.load(raw / "raw.npz")
    sym = mesh = None
    if model is not None:
        sym = SymmetryGroup.from_models_info(model / "model" / "models_info.json", obj_id)
        mesh = model / "model" / "model.obj"
    res, check = smooth_with_depth_check(est, params, sym, Session(session, frames=frames), mesh)
    write_result(res, out / "refined", plot=True, depth_check=check)
