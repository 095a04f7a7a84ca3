"""Session-level tasks: validation and depth registration."""

from __future__ import annotations

import json
from pathlib import Path

from dynopets.session.config import CheckParams
from tasks.cache import stage_task


class SessionDefects(ValueError):
    """The session failed ``dynopets check``."""


@stage_task("check", version="2")
def check_stage(out: Path, session: Path, params: CheckParams) -> None:
    """Validate the session; fail the flow with every defect named.

    With ``check.frame_cache`` the folder also keeps the decoded depth and masks
    (:mod:`dynopets.session.framecache`), which the later stages read as ``frames``.
    """
    from dynopets.session.check import check_session

    rep = check_session(session, params, frame_cache=out if params.frame_cache else None)
    if not rep.ok:
        raise SessionDefects(f"{session}: {len(rep.errors)} defect(s):\n  " + "\n  ".join(rep.errors))
    (out / "check.json").write_text(json.dumps({"n_frames": rep.n_frames, "warnings": rep.warnings}, indent=2) + "\n")
