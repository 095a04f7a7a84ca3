"""``dynopets view``: a rerun recording of a session (and its ground truth, if any)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr

from dynopets.geometry.interp import interpolate_poses
from dynopets.session.loader import Session
from dynopets.viz.config import ViewParams
from dynopets.viz.rr import open_recording, rgb_image, set_frame, trajectory, transform

GREEN, ORANGE, BLUE, GREY = (40, 200, 90), (255, 150, 30), (60, 120, 255), (150, 150, 150)


def _log_static(rec: rr.RecordingStream, s: Session) -> None:
    sen = s.meta.sensor
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/camera/rgb",
        rr.Pinhole(image_from_camera=s.K_rgb, resolution=[sen.rgb.width, sen.rgb.height], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1),
        static=True,
    )
    rec.log("world/camera/depth_cam", transform(s.T_d2c), static=True)
    rec.log(
        "world/camera/depth_cam/depth",
        rr.Pinhole(image_from_camera=s.K_depth, resolution=[sen.depth.width, sen.depth.height], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.05),
        static=True,
    )


def _ground_truth(s: Session):
    # evaluation-only access: the viewer shows ground truth where it exists
    from dynopets.session.ground_truth import GT_DIR, load_ground_truth

    if not (s.root / GT_DIR / "gt.yaml").exists():
        return None
    return load_ground_truth(s.root)


def _log_model(rec: rr.RecordingStream, gt) -> None:
    p = gt.model_path
    if p is None or not p.exists():
        return
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(p))
    if len(mesh.triangles) == 0:
        return
    kw = {}
    if mesh.has_vertex_colors():
        kw["vertex_colors"] = (np.asarray(mesh.vertex_colors) * 255).astype(np.uint8)
    rec.log(
        "world/object/model",
        rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, np.float32), triangle_indices=np.asarray(mesh.triangles, np.uint32), **kw),
        static=True,
    )


def log_session(root: str | os.PathLike, out: str | os.PathLike, params: ViewParams | None = None, spawn: bool = False, progress: bool = True) -> Path:
    """Write a rerun recording of a session.

    Shows RGB, depth and masks on a ``frame`` timeline, the pinhole cameras,
    and, where ground truth exists, the camera (``T_c2m``) and object
    (``T_o2m``) trajectories and the object model. Without ground truth the
    camera is placed by the raw Mocap body poses (clock offset unknown) or at
    the origin.

    Parameters
    ----------
    root : path
        Session folder.
    out : path
        ``.rrd`` output.
    params : ViewParams
    spawn : bool
        Open the viewer too.
    progress : bool
        Progress bar.

    Returns
    -------
    out : Path
    """
    params = params or ViewParams()
    s = Session(root)
    out = Path(out)
    tmp = out.with_name(f".{out.name}.partial")
    rec = open_recording(s.name, tmp, spawn=spawn)
    _log_static(rec, s)
    gt = _ground_truth(s)
    T_c2m = None
    if gt is not None:
        T_c2m = gt.T_c2m
        rec.log("world/trajectories/camera_gt", trajectory(gt.T_c2m, BLUE), static=True)
        rec.log("world/trajectories/object_gt", trajectory(gt.T_o2m, GREEN), static=True)
        _log_model(rec, gt)
    cam = s.mocap_camera
    if cam is not None:
        ok = np.isfinite(cam.T).all(axis=(1, 2))
        rec.log("world/mocap/camera_body", rr.Points3D(cam.T[ok, :3, 3], colors=[GREY], radii=0.001), static=True)
        if T_c2m is None and ok.sum() >= 2:
            # no clock sync yet: show the body where the frames would be if offset were 0
            T_c2m, valid = interpolate_poses(cam.t[ok], cam.T[ok], s.timestamps, max_gap=0.1)
            T_c2m[~valid] = np.nan
    iterator = range(0, s.n_frames, params.every_nth_frame)
    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task = bar.add_task(f"logging {s.name}", total=len(iterator))
    try:
        for i in iterator:
            set_frame(rec, int(s.frame_ids[i]), float(s.timestamps[i]))
            if T_c2m is not None and np.isfinite(T_c2m[i]).all():
                rec.log("world/camera", transform(T_c2m[i]))
            if gt is not None:
                rec.log("world/object", transform(gt.T_o2m[i]))
            rec.log("world/camera/rgb/image", rgb_image(s, i, None, params.jpeg_quality))  # a JPEG frame is not decoded
            mask = s.mask(i)
            if mask is not None:
                rec.log("world/camera/rgb/mask", rr.SegmentationImage(mask.astype(np.uint8)))
            rec.log("world/camera/depth_cam/depth/image", rr.DepthImage(s.depth(i), meter=1.0))
            if bar is not None:
                bar.advance(task)
    finally:
        if bar is not None:
            bar.stop()
        rec.flush()
        rec.disconnect()
    os.replace(tmp, out)
    return out
