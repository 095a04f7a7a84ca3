"""Depth-to-RGB registration: speed (frames/s at 640x480) and accuracy against RGB-frame depth.

Usage::

    python benchmarks/bench_depth_registration.py [--session SIM_SESSION] [--frames N]

With ``--session`` (a simulator session written with ``write_gt_rgb_depth=true``)
the frames, intrinsics and ``ground_truth/depth_rgb/`` come from it. Without
it, an exact ray-cast room (tests/calib_synth.py) with RealSense-like
intrinsics (depth f=475, RGB f=610, 2.5 cm baseline) is used.

Prints frames/s and, per frame and overall: median |error| (mm) on pixels
valid in both, the coverage, and two false-value rates over pixels where the
reference has depth:

- ``false``: |error| > ``calib.registration.false_error_m`` (1 cm). With the
  simulator's depth noise (sigma = k z^2, k = sim.depth_noise_k: 1 cm at 2 m)
  this counts sensor noise on far walls, not registration errors;
- ``wrong-surface``: |error| > max(1 cm, 4 sigma(z)), i.e. a value that cannot
  be the reference surface plus sensor noise (bleeding, z-buffer or
  footprint errors). ``--noise-k 0`` makes both the same.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dynopets.calib.depth_registration import register_depth  # noqa: E402
from dynopets.config import load_params  # noqa: E402


def synthetic_frames(n: int):
    from dynopets.geometry import make_T, so3_exp
    from tests.calib_synth import K_matrix, look_at, room_scene

    sc = room_scene()
    Kd, Kc = K_matrix(475, 319.5, 239.5), K_matrix(610, 321.0, 238.0)
    T_d2c = make_T(so3_exp([0.004, -0.006, 0.002]), [-0.025, 0.0005, 0.001])
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(n):
        eye = rng.uniform([-0.8, -1.2, 0.8], [0.8, 0.3, 1.5])
        tgt = rng.uniform([-0.3, 0.8, 0.5], [0.6, 1.4, 1.0])
        T_c2w = look_at(eye, tgt)
        gt = sc.render(Kc, T_c2w, 480, 640)
        dd = np.round(sc.render(Kd, T_c2w @ T_d2c, 480, 640) / 0.001) * 0.001
        frames.append((dd.astype(np.float32), gt.astype(np.float32)))
    return Kd, T_d2c, Kc, (480, 640), frames


def session_frames(root: Path, n: int):
    from dynopets.session import Session

    s = Session(root)
    gt_dir = root / "ground_truth" / "depth_rgb"
    if not gt_dir.is_dir():
        raise SystemExit(f"{gt_dir}: missing; simulate with sim.write_gt_rgb_depth=true")
    frames = []
    for i in np.linspace(0, s.n_frames - 1, min(n, s.n_frames)).astype(int):
        g = cv2.imread(str(gt_dir / f"{int(s.frame_ids[i]):06d}.png"), cv2.IMREAD_UNCHANGED)
        frames.append((s.depth(i), g.astype(np.float32) * 1e-4))
    m = s.meta.sensor
    return s.K_depth, s.T_d2c, s.K_rgb, (m.rgb.height, m.rgb.width), frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=200, help="timed calls")
    ap.add_argument("--noise-k", type=float, default=None, help="depth noise sigma = k z^2 (default: sim.depth_noise_k with --session, else 0)")
    a = ap.parse_args()
    P = load_params()
    p = P.calib.registration
    k_noise = a.noise_k if a.noise_k is not None else (P.sim.depth_noise_k if a.session else 0.0)
    Kd, T, Kc, size, frames = session_frames(a.session, a.frames) if a.session else synthetic_frames(a.frames)
    src = str(a.session) if a.session else "ray-cast room (synthetic)"
    print(f"source: {src}; RGB {size[1]}x{size[0]}, depth {frames[0][0].shape[1]}x{frames[0][0].shape[0]}")
    register_depth(frames[0][0], Kd, T, Kc, size, p)  # warm the ray cache
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(a.repeat):
        register_depth(frames[k % len(frames)][0], Kd, T, Kc, size, p)
    dt = (time.perf_counter() - t0) / a.repeat
    dc = (time.process_time() - c0) / a.repeat
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"speed: {1.0 / dt:.1f} frames/s wall ({dt * 1e3:.2f} ms/frame, mean of {a.repeat} calls); "
          f"{1.0 / dc:.1f} frames/s of process CPU time ({dc * 1e3:.2f} ms); load average {load:.1f} on {os.cpu_count()} CPUs")
    errs, n_false, n_wrong, n_ref, n_cov = [], 0, 0, 0, 0
    for k, (dd, gt) in enumerate(frames):
        out = register_depth(dd, Kd, T, Kc, size, p)
        ref = gt > 0
        both = ref & (out > 0)
        e = np.abs(out - gt)[both]
        f = int((e > p.false_error_m).sum())
        w = int((e > np.maximum(p.false_error_m, 4 * k_noise * gt[both] ** 2)).sum())
        errs.append(e)
        n_false, n_wrong, n_ref, n_cov = n_false + f, n_wrong + w, n_ref + int(ref.sum()), n_cov + int(both.sum())
        print(f"  frame {k}: median {np.median(e) * 1e3:.3f} mm, false {100 * f / ref.sum():.3f} %, "
              f"wrong-surface {100 * w / ref.sum():.3f} %, coverage {100 * both.sum() / ref.sum():.2f} %")
    e = np.concatenate(errs)
    print(f"overall ({len(frames)} frames): median |err| {np.median(e) * 1e3:.3f} mm; false (>{p.false_error_m * 1e3:.0f} mm) "
          f"{100 * n_false / n_ref:.3f} %; wrong-surface (>max(1 cm, 4 sigma), k={k_noise}) {100 * n_wrong / n_ref:.3f} % "
          f"of reference pixels; coverage {100 * n_cov / n_ref:.2f} %")


if __name__ == "__main__":
    main()
