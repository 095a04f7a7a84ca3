"""Relative-pose tasks: point tracks (imported or built-in) and registered edges."""

from __future__ import annotations

from pathlib import Path

from dynopets.relative.config import RelativeParams
from tasks.cache import stage_task


@stage_task("tracks", version="1")
def tracks_stage(out: Path, session: Path, source: str, params: RelativeParams) -> None:
    """``tracks.npz`` from imported CoTracker output or the built-in LK tracker."""
    from dynopets.session import Session

    s = Session(session)
    size = (s.meta.sensor.rgb.width, s.meta.sensor.rgb.height)
    if source == "cotracker":
        from dynopets.relative.tracks import import_tracks

        assert s.meta.estimates.cotracker is not None
        tr = import_tracks(s.root / s.meta.estimates.cotracker, "cotracker", size, size)
    else:
        from dynopets.relative.tracker import track_session

        tr = track_session(s, params.tracker)
    tr.save(out / "tracks.npz")


@stage_task("edges", version="8")
def edges_stage(out: Path, session: Path, tracks: Path, params: RelativeParams, seed: int, frames: Path | None = None) -> None:
    """Relative edges ``edges.npz`` (RelativeEdges) with information matrices.

    ``frames``: the check stage folder (its frame cache, if any, replaces PNG decoding).
    """
    from dynopets.relative.build import build_edges, session_seed
    from dynopets.relative.tracks import Tracks
    from dynopets.session import Session

    s = Session(session, frames=frames)
    tr = Tracks.load(tracks / "tracks.npz")
    res = build_edges(s, tr, params, seed=session_seed(seed, s.name))
    res.edges.save(out / "edges.npz")
