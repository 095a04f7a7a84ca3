"""``simulate_session``: write a synthetic capture session with exact ground truth.

Sessions follow ``docs/session-format.md``; the simulator is described in
``docs/simulator.md``. The folder is built under a temporary name and renamed
when complete (:func:`dynopets.io.atomic.atomic_dir`); a digest of all inputs
(``ground_truth/sim_digest.txt``) lets an identical second call return at once.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from threadpoolctl import threadpool_limits

from dynopets.io.atomic import atomic_dir, atomic_write_text
from dynopets.session.ground_truth import GroundTruth, write_ground_truth
from dynopets.sim.config import SimParams
from dynopets.sim.errors import SimError
from dynopets.sim.objects import builtin_object
from dynopets.sim.outputs import write_estimates, write_meta_files, write_models
from dynopets.sim.pipeline import SimArgs, render_session

KINDS = ("capture", "calibration", "scan")
DIGEST_FILE = "ground_truth/sim_digest.txt"
# parameters that change how fast a session is made, not what is in it
EXECUTION_ONLY = frozenset({"write_workers", "render_workers", "parallel_min_frames"})


def _content_params(p: SimParams) -> dict:
    return {k: v for k, v in p.model_dump(mode="json").items() if k not in EXECUTION_ONLY}


def _digest(p: SimParams, n: int, seed: int, obj: str | None, mesh: Path | None, kind: str, validation: bool, name: str) -> str:
    h = hashlib.sha256()
    doc = {"params": _content_params(p), "frames": n, "seed": seed, "object": obj, "kind": kind,
           "validation": validation, "name": name, "mesh": None if mesh is None else str(mesh.resolve())}
    h.update(json.dumps(doc, sort_keys=True).encode())
    if mesh is not None:
        for f in sorted(mesh.parent.iterdir()):
            if f.is_file() and (f == mesh or f.suffix.lower() in (".mtl", ".png", ".jpg")):
                h.update(f.name.encode())
                h.update(hashlib.sha256(f.read_bytes()).digest())
    src = Path(__file__).resolve().parents[1]
    for f in sorted(list((src / "sim").glob("*.py")) + [src / "session" / "writer.py", src / "session" / "ground_truth.py"]):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def simulate_session(out: str | os.PathLike, p: SimParams, frames: int | None = None, seed: int = 0,
                     object_name: str | None = None, mesh: str | os.PathLike | None = None, kind: str = "capture",
                     validation: bool = False, force: bool = False, progress: bool = False) -> Path:
    """Write a synthetic session (capture, calibration or scan) with exact ground truth.

    Parameters
    ----------
    out : path
        Session folder to write (replaced atomically).
    p : SimParams
    frames : int, optional
        Number of frame indices (default ``p.frames``); dropped frames are among them.
    seed : int
        Session seed; same seed and parameters give byte-identical files.
    object_name : str, optional
        Built-in object (``bottle bowl camera can laptop mug box``), default ``p.object``.
    mesh : path, optional
        Any textured OBJ/PLY (metres) instead of a built-in object.
    kind : {"capture", "calibration", "scan"}
    validation : bool
        Also write Mocap of an object rigid body (``mocap/object_body.csv``).
    force : bool
        Rewrite even if an identical session exists.
    progress : bool
        Show a progress bar.

    Returns
    -------
    out : Path

    Raises
    ------
    SimError
        Bad kind, unknown object, unreadable mesh.
    """
    out = Path(out)
    if kind not in KINDS:
        raise SimError(f"unknown session kind {kind!r}; use one of {', '.join(KINDS)}")
    if mesh is not None and object_name is not None:
        raise SimError("pass either --object or --mesh, not both")
    mesh = None if mesh is None else Path(mesh)
    if mesh is not None and not mesh.exists():
        raise SimError(f"{mesh}: mesh file not found; pass an existing textured OBJ/PLY to --mesh")
    n = int(frames if frames is not None else p.frames)
    if n < 2:
        raise SimError(f"--frames must be at least 2, got {n}")
    obj_name = None if (mesh is not None or kind == "calibration") else (object_name or p.object)
    if obj_name is not None:
        builtin_object(obj_name)  # validates the name before any work
    digest = _digest(p, n, seed, obj_name, mesh, kind, validation, out.name)
    dfile = out / DIGEST_FILE
    if not force and dfile.exists() and (out / "session.yaml").exists() and dfile.read_text().strip() == digest:
        return out
    # BLAS threads only slow down the many small (N, 3) @ (3, 3) products (up to 50x on a loaded machine)
    with atomic_dir(out, replaces=("session.yaml",)) as tmp, threadpool_limits(1, user_api="blas"):
        _build(tmp, out.name, p, n, seed, obj_name, mesh, kind, validation, progress)
        atomic_write_text(tmp / DIGEST_FILE, digest + "\n")
    return out


def _build(root: Path, name: str, p: SimParams, n: int, seed: int, obj_name: str | None, mesh: Path | None,
           kind: str, validation: bool, progress: bool) -> None:
    plan, job, res = render_session(root, SimArgs(p, n, seed, obj_name, mesh, kind), progress)
    rgb_i, depth_i, T_d2c, keep, dropped, t_rows = plan.rgb, plan.depth, plan.T_d2c, plan.keep, plan.dropped, plan.t_rows
    obj, motion, cam, T_t2m = plan.obj, plan.motion, plan.cam, plan.T_t2m
    T_c2m, T_o2m, T_o2c = plan.poses()
    mask_mode = job.mask_mode
    events: dict[str, list[int]] = {"dropped_frames": dropped}
    if obj is not None:
        events["mask_missing"] = sorted(int(keep[r]) for r, m in mask_mode.items() if m == "missing")
        events["mask_partial"] = sorted(int(keep[r]) for r, m in mask_mode.items() if m == "partial")
        _flag_invisible(root, res.object_px, keep, mask_mode)
    est_events = write_estimates(root, p, seed, kind, keep, T_o2c, t_rows, obj, res)
    events.update(est_events)
    model = write_models(root, p, seed, obj) if obj is not None else None
    mocap = write_meta_files(root, name, p, seed, kind, validation, rgb_i, depth_i, T_d2c, keep, t_rows, res, cam, motion,
                             obj, obj_name, model, T_t2m)
    extra = {
        "simulator": "dynopets.sim", "seed": int(seed), "kind": kind, "frames": int(n),
        "object": None if obj is None else obj.name, "category": None if obj is None else obj.category,
        "hand": bool(job.hand_ids), "mocap_gaps": mocap["gaps"],
        "K_rgb": rgb_i.K.tolist(), "K_depth": depth_i.K.tolist(), "T_d2c": T_d2c.round(12).tolist(),
        "gt_depth_rgb_unit_m": 1e-4 if p.write_gt_rgb_depth else None,
        "sim_params": _content_params(p),
    }
    if model is not None:
        extra["models_info"] = model["models_info"]
    if kind == "calibration":
        extra["board"] = {"cols": p.board_cols, "rows": p.board_rows, "square_m": p.board_square_m,
                          "margin_squares": p.board_margin_squares, "origin": "first inner corner, x along cols, y along rows, z into the board"}
    gt = GroundTruth(
        frame_index=keep, t_device=t_rows, T_o2c=T_o2c, T_c2m=T_c2m, T_o2m=T_o2m, T_c2cb=mocap["T_c2cb"],
        T_s2o=None if model is None else model["T_s2o"], scan_unit_to_m=1.0 if model is None else model["unit"],
        clock_offset_s=mocap["offset"], clock_drift=mocap["drift"], T_o2ob=mocap.get("T_o2ob"), T_t2m=T_t2m,
        model_file=None if model is None else model["model_file"], events=events, extra=extra,
    )
    write_ground_truth(root, gt)


def _flag_invisible(root: Path, object_px, keep, mask_mode: dict) -> None:
    """``masks/flags.json`` for frames where the object is not visible at all (out of view, hidden by the
    hand): their masks are empty, and, as ``dynopets import-masks`` would, they are flagged ``empty``
    (downstream stages treat them as unreliable). Injected ``mask_missing`` frames stay unflagged defects."""
    import json

    import cv2

    from dynopets.masks.flags import FLAGS_FILE
    from dynopets.session.writer import frame_name

    frames = {}
    for r in range(len(keep)):
        if mask_mode.get(r, "normal") == "missing" or int(object_px[r]) > 2000:
            continue  # injected defect, or plainly visible
        idx = int(keep[r])
        m = cv2.imread(str(root / "masks" / f"{frame_name(idx)}.png"), cv2.IMREAD_GRAYSCALE)
        if m is not None and not (m > 127).any():  # a sliver the SAM2-like noise removed, or nothing
            frames[str(idx)] = {"flags": ["empty"]}
    if frames:
        doc = {"source": "dynopets.sim: object not visible in these frames", "frames": frames}
        atomic_write_text(root / "masks" / FLAGS_FILE, json.dumps(doc, indent=1, sort_keys=True) + "\n")

