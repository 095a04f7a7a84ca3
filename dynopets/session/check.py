"""``dynopets check``: validate a session end to end, one frame at a time.

Every defect is reported with the file, the frame and what to do about it.
Depth and mask images are decoded a few frames ahead on two threads and only their
sizes and pixel counts are kept, so memory does not grow with session length; RGB
frames are read only as far as their header and end marker
(:mod:`dynopets.session.imageheader`: size, and whether the file is whole).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dynopets.session.config import CheckParams
from dynopets.session.loader import FRAMES_CSV, Session, SessionError
from dynopets.session.prefetch import prefetched


@dataclass
class CheckReport:
    """Result of :func:`check_session`.

    Attributes
    ----------
    n_frames : int
    errors : list of str
        Defects; a session with any is not usable.
    warnings : list of str
        Oddities that do not stop the pipeline (e.g. a dropped frame).
    """

    n_frames: int = 0
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors


def _check_timestamps(s: Session, params: CheckParams, rep: CheckReport) -> None:
    path = s.root / FRAMES_CSV
    t = s.timestamps
    if s.n_frames == 0:
        rep.errors.append(f"{path}: no frames listed")
        return
    if not np.isfinite(t).all():
        i = int(np.argmin(np.isfinite(t)))
        rep.errors.append(f"{path}: frame {s.frame_ids[i]} (line {i + 2}): timestamp is not a number")
        return
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    for k in bad[:5]:
        rep.errors.append(
            f"{path}: frame {s.frame_ids[k + 1]} (line {k + 3}): timestamp {t[k + 1]:.6f} is not after the previous "
            f"frame's {t[k]:.6f}; timestamps must strictly increase (re-export with device timestamps)"
        )
    if len(bad) > 5:
        rep.errors.append(f"{path}: {len(bad) - 5} more non-monotonic timestamps")
    ids = s.frame_ids
    if len(np.unique(ids)) != len(ids) or (np.diff(ids) <= 0).any():
        k = int(np.flatnonzero(np.diff(ids) <= 0)[0]) if (np.diff(ids) <= 0).any() else 0
        rep.errors.append(f"{path}: line {k + 3}: frame index {ids[k + 1]} does not increase; indices must be unique and increasing")
    fps = s.meta.sensor.fps
    long_gaps = np.flatnonzero(dt > params.frame_gap_factor / fps)
    for k in long_gaps[:5]:
        rep.warnings.append(f"{path}: {dt[k]:.3f} s gap before frame {ids[k + 1]} (dropped frames?)")


def _check_mocap(s: Session, params: CheckParams, rep: CheckReport) -> None:
    m = s.meta.mocap
    if m is None:
        return
    for which in ("camera_body", "object_body"):
        body = getattr(m, which)
        if body is None:
            continue
        path = s.root / body.file
        try:
            stream = s.mocap_camera if which == "camera_body" else s.mocap_object
        except SessionError as e:
            rep.errors.append(str(e))
            continue
        assert stream is not None
        if len(stream.t) < 2:
            rep.errors.append(f"{path}: fewer than 2 Mocap rows")
            continue
        nan_rows = np.flatnonzero(~np.isfinite(stream.T).all(axis=(1, 2)))
        if len(nan_rows):
            lines = ", ".join(str(r + 2) for r in nan_rows[:5])
            rep.errors.append(
                f"{path}: {len(nan_rows)} row(s) with NaN/empty pose (lines {lines}{'...' if len(nan_rows) > 5 else ''}); "
                "delete untracked rows from the export (gaps shorter than "
                f"check.mocap_max_gap_s={params.mocap_max_gap_s} s are interpolated)"
            )
        if not np.isfinite(stream.t).all() or (np.diff(stream.t) <= 0).any():
            k = int(np.flatnonzero(~(np.diff(stream.t) > 0))[0])
            rep.errors.append(f"{path}: line {k + 3}: Mocap timestamps must strictly increase")
            continue
        gaps = np.flatnonzero(np.diff(stream.t) > params.mocap_max_gap_s)
        for k in gaps[:5]:
            rep.errors.append(
                f"{path}: Mocap dropout of {stream.t[k + 1] - stream.t[k]:.3f} s after line {k + 2} "
                f"(t={stream.t[k]:.3f}); longer than check.mocap_max_gap_s={params.mocap_max_gap_s} s: frames in it "
                "cannot get a Mocap pose (raise the limit in params.yaml or re-export the take)"
            )


def _check_frames(s: Session, params: CheckParams, rep: CheckReport, progress: bool, cache_dir: Path | None = None) -> None:
    sensor = s.meta.sensor
    want_rgb = (sensor.rgb.height, sensor.rgb.width)
    want_d = (sensor.depth.height, sensor.depth.width)
    it = range(s.n_frames)
    flagged = _mask_flags(s)
    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task = bar.add_task(f"checking {s.n_frames} frames", total=s.n_frames)
    has_masks = s.meta.masks is not None

    def facts(i: int) -> tuple:
        """Decode frame ``i`` (on a worker thread) and keep only what the checks need, or the SessionError."""
        def get(read, fact):
            try:
                return fact(read(i))
            except SessionError as e:
                return e

        # the RGB size from the file's header (and its end marker): decoding every RGB frame cost ~1.3 s per 500;
        # the decoded depth and mask are kept for the frame cache only
        keep = writer is not None
        return (get(s.rgb_size, lambda a: a), get(s.depth_raw, lambda a: (a.shape, bool(a.any()), a if keep else None)),
                get(s.mask, lambda a: (a.shape, int(a.sum()), a if keep else None)) if has_masks else None)

    writer = None
    if cache_dir is not None:
        from dynopets.session.framecache import FrameCacheWriter

        writer = FrameCacheWriter(cache_dir, s.n_frames, want_d, want_rgb if has_masks else None)
    complete = False
    try:
        # two threads decode (OpenCV releases the GIL); messages are composed here, in frame order
        for i, (rgb, dep, msk) in prefetched(facts, it, ahead=8, workers=2):
            fid = s.frame_ids[i]
            if isinstance(rgb, SessionError):
                rep.errors.append(str(rgb))
            elif rgb != want_rgb:
                rep.errors.append(
                    f"{s.rgb_path(i)}: frame {fid}: RGB size {rgb[1]}x{rgb[0]} does not match "
                    f"sensor.rgb {want_rgb[1]}x{want_rgb[0]} in session.yaml"
                )
            if isinstance(dep, SessionError):
                rep.errors.append(str(dep))
            elif dep[0] != want_d:
                rep.errors.append(
                    f"{s.depth_path(i)}: frame {fid}: depth size {dep[0][1]}x{dep[0][0]} does not match "
                    f"sensor.depth {want_d[1]}x{want_d[0]} in session.yaml"
                )
            elif not dep[1]:
                rep.warnings.append(f"{s.depth_path(i)}: frame {fid}: depth image has no valid pixel")
            if has_masks:
                if isinstance(msk, SessionError):
                    rep.errors.append(str(msk))
                elif msk[0] != want_rgb:
                    rep.errors.append(f"{s.mask_path(i)}: frame {fid}: mask size {msk[0][::-1]} does not match the RGB size")
                elif msk[1] < params.min_mask_pixels and "empty" in flagged.get(fid, ()):
                    rep.warnings.append(f"{s.mask_path(i)}: frame {fid}: mask is empty (flagged in masks/flags.json; "
                                        "downstream stages treat the frame as unreliable)")
                elif msk[1] < params.min_mask_pixels:
                    rep.errors.append(
                        f"{s.mask_path(i)}: frame {fid}: mask is empty; re-run segmentation for this frame "
                        "or re-import masks (`dynopets import-masks`), which flags such frames"
                    )
            if writer is not None and not rep.errors:  # after the first defect the cache is dropped anyway
                writer.append(dep[2], msk[2] if has_masks else None)
            if bar is not None:
                bar.advance(task)
        complete = not rep.errors
    finally:
        if writer is not None:
            writer.close(complete)
        if bar is not None:
            bar.stop()


def _mask_flags(s: Session) -> dict[int, list[str]]:
    """Frame index -> flags of ``masks/flags.json`` (``dynopets import-masks`` or the simulator); {} if unreadable."""
    from dynopets.masks.flags import read_mask_flags

    try:
        return read_mask_flags(s)
    except (ValueError, AttributeError, TypeError, KeyError):
        return {}  # a malformed flags file flags nothing; empty masks then stay errors


def _check_files(s: Session, rep: CheckReport) -> None:
    obj = s.meta.object
    if obj is not None:
        p = s.scan_path
        assert p is not None
        if not p.exists():
            rep.errors.append(f"{p}: raw scan listed in session.yaml (object.scan) is missing; restore the file or fix object.scan")
        elif p.suffix.lower() not in (".obj", ".ply"):
            rep.errors.append(f"{p}: raw scan must be OBJ or PLY, got {p.suffix}")
    est = s.meta.estimates
    for name, rel in (("foundationpose", est.foundationpose), ("cotracker", est.cotracker)):
        if rel is not None and not (s.root / rel).exists():
            rep.errors.append(f"{s.root / rel}: estimates.{name} listed in session.yaml but missing; restore it, or remove "
                              "the entry from session.yaml (annotate then uses the built-in one: flow.absolute_source / tracks_source auto)")


def check_session(root: str | os.PathLike, params: CheckParams | None = None, progress: bool = False,
                  frame_cache: str | os.PathLike | None = None) -> CheckReport:
    """Validate a session folder.

    Parameters
    ----------
    root : path
        Session folder.
    params : CheckParams, optional
        Thresholds (``params.yaml`` section ``check``).
    progress : bool
        Show a progress bar while frames are decoded.
    frame_cache : path, optional
        An existing folder: keep the decoded depth and masks there
        (:mod:`dynopets.session.framecache`), if the session has no defect.

    Returns
    -------
    report : CheckReport
        ``report.ok`` is False if any defect was found; messages name the
        file and frame.
    """
    params = params or CheckParams()
    rep = CheckReport()
    try:
        s = Session(Path(root))
    except SessionError as e:
        rep.errors.append(str(e))
        return rep
    rep.n_frames = s.n_frames
    _check_timestamps(s, params, rep)
    _check_mocap(s, params, rep)
    _check_files(s, rep)
    _check_frames(s, params, rep, progress, None if frame_cache is None or rep.errors else Path(frame_cache))
    return rep
