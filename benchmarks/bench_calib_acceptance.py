"""Acceptance figures of issue 5 on simulated sessions (several seeds).

For every seed it simulates (or reuses, under ``--workdir``) a calibration session
and a capture session of the same rig (the simulator derives ``T_c2cb`` from the
seed), with the capture's clock offset magnitude set explicitly, then prints:

- hand-eye from the calibration session: rotation / translation error of
  ``T_c2cb`` and ``T_t2m``, clock-offset error, residuals;
- capture sync with the calibrated ``T_c2cb``: offset error and the per-frame
  ``T_c2m`` error (median / max over valid frames), and the same with the
  ground-truth ``T_c2cb`` (sync isolated), and with the ground-truth camera motions of the
  same frame pairs in place of the VO (the offset estimator's own error); the VO rotation
  error per frame lag;
- depth registration against ``ground_truth/depth_rgb``: median |error|,
  false (> 1 cm) and wrong-surface (> max(1 cm, 4 sigma(z))) rates, coverage, and the same
  figures of the depth sensor's own noise on the same pixels (the floor; the excess over it is
  what registration adds);
- optionally (``--drift``) a capture with a large clock drift, estimated.

Offsets are compared at the median frame time (``offset + drift * t``), the
quantity that maps frames to Mocap. Usage::

    python benchmarks/bench_calib_acceptance.py [--seeds 1 2 3] [--size 640 480]
        [--calib-frames 200] [--capture-frames 240] [--workdir /tmp/dynopets_bench_calib] [--drift]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dynopets.calib.calib_session import calibrate_session  # noqa: E402
from dynopets.calib.depth_registration import register_depth  # noqa: E402
from dynopets.calib.sync import RelPoses, synchronise, vo_pairs  # noqa: E402
from dynopets.config import load_params  # noqa: E402
from dynopets.geometry import inv_T, rot_angle_deg  # noqa: E402
from dynopets.session import Session  # noqa: E402
from dynopets.session.ground_truth import load_ground_truth  # noqa: E402
from dynopets.sim.simulate import simulate_session  # noqa: E402

OFFSETS = {1: 0.9, 2: 0.3, 3: 0.95, 4: 0.6, 5: 0.15}


def simulate(out: Path, kind: str, frames: int, seed: int, size, **upd) -> Path:
    if (out / "session.yaml").exists():
        return out
    p = load_params().sim.model_copy(update={"width": size[0], "height": size[1], **upd})
    t = time.time()
    simulate_session(out, p, frames=frames, seed=seed, kind=kind)
    print(f"  simulated {out.name} ({kind}, {frames} frames) in {time.time() - t:.0f} s", flush=True)
    return out


def pose_err(A, B):
    return rot_angle_deg(A[:3, :3].T @ B[:3, :3]), float(np.linalg.norm(A[:3, 3] - B[:3, 3]))


def tc2m_err(res, gt):
    idx = {int(f): k for k, f in enumerate(gt.frame_index)}
    k = np.array([idx[int(f)] for f in res.frame_index])
    v = res.valid
    G = gt.T_c2m[k][v]
    er = rot_angle_deg(np.swapaxes(res.T_c2m[v, :3, :3], 1, 2) @ G[:, :3, :3])
    et = np.linalg.norm(res.T_c2m[v, :3, 3] - G[:, :3, 3], axis=1)
    return np.atleast_1d(er), et, int(v.sum()), len(v)


def depth_figures(root: Path, n: int, k_noise: float, p) -> dict[str, float]:
    """Registration figures against ``ground_truth/depth_rgb`` and their sensor-noise floors.

    Returns a dict: ``median`` |error| (m), ``false`` % (|error| > ``p.false_error_m``), ``wrong`` %
    (> max(1 cm, 4 sigma(z))), ``coverage`` % (all over the reference pixels); the floors are the same
    statistics of the depth camera's own noise on the same pixels (those with a registered value), i.e.
    of the simulator's sensor model applied to the reference depth: ``floor_median`` (Gaussian noise
    sigma = k z^2, the figure printed before), ``floor_false`` / ``floor_wrong`` % (that noise plus the
    sensor's depth quantisation, ``sensor.depth_scale_m``), so ``false - floor_false`` is what registration
    adds to the 1 cm "false value" rate beyond the sensor's own noise.
    """
    s = Session(root)
    size = (s.meta.sensor.rgb.height, s.meta.sensor.rgb.width)
    q = float(s.meta.sensor.depth_scale_m)
    rng, rng_s = np.random.default_rng(0), np.random.default_rng(1)  # floor_median's draws stay those of earlier runs
    errs, floor, nf, nw, nr, nc, ff, fw = [], [], 0, 0, 0, 0, 0, 0
    for i in np.linspace(0, s.n_frames - 1, n).astype(int):
        g = cv2.imread(str(root / "ground_truth" / "depth_rgb" / f"{int(s.frame_ids[i]):06d}.png"), cv2.IMREAD_UNCHANGED)
        g = g.astype(np.float32) * 1e-4
        out = register_depth(s.depth(i), s.K_depth, s.T_d2c, s.K_rgb, size, p)
        ref = g > 0
        both = ref & (out > 0)
        e = np.abs(out - g)[both]
        errs.append(e)
        gb = g[both].astype(np.float64)
        sig = k_noise * gb**2
        floor.append(np.abs(rng.normal(0.0, 1.0, int(both.sum())) * sig))
        # the sensor's own reading of the reference depth: noise, then quantisation (independent draws)
        ef = np.abs(np.round((gb + rng_s.normal(0.0, 1.0, gb.size) * sig) / q) * q - gb)
        thr_w = np.maximum(p.false_error_m, 4 * sig)
        nf += int((e > p.false_error_m).sum())
        nw += int((e > thr_w).sum())
        ff += int((ef > p.false_error_m).sum())
        fw += int((ef > thr_w).sum())
        nr, nc = nr + int(ref.sum()), nc + int(both.sum())
    return {"median": float(np.median(np.concatenate(errs))), "false": 100 * nf / nr, "wrong": 100 * nw / nr,
            "coverage": 100 * nc / nr, "floor_median": float(np.median(np.concatenate(floor))),
            "floor_false": 100 * ff / nr, "floor_wrong": 100 * fw / nr}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3], help="rigs to evaluate (none: only --drift / --depth-noise-free)")
    ap.add_argument("--drift-seed", type=int, default=1)
    ap.add_argument("--size", type=int, nargs=2, default=[640, 480])
    ap.add_argument("--calib-frames", type=int, default=200)
    ap.add_argument("--capture-frames", type=int, default=240)
    ap.add_argument("--depth-frames", type=int, default=10)
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/dynopets_bench_calib"))
    ap.add_argument("--drift", action="store_true", help="also a capture with clock drift 4e-4 s/s, estimated")
    ap.add_argument("--drift-frames", type=int, default=None, help="frames of the drift capture (default --capture-frames)")
    ap.add_argument("--depth-noise-free", action="store_true", help="also registration on noise-free simulated depth")
    a = ap.parse_args()
    P = load_params()
    cp = P.calib
    w = a.workdir / f"{a.size[0]}x{a.size[1]}"
    rows = []
    for seed in a.seeds:
        print(f"seed {seed}", flush=True)
        cal = simulate(w / f"calib_s{seed}", "calibration", a.calib_frames, seed, a.size)
        mag = OFFSETS.get(seed, 0.5)
        cap = simulate(w / f"capture_s{seed}_o{mag}", "capture", a.capture_frames, seed, a.size,
                       write_gt_rgb_depth=True, clock_offset_s=(mag, mag))
        gtc, gtp = load_ground_truth(cal), load_ground_truth(cap)
        assert np.allclose(gtc.T_c2cb, gtp.T_c2cb), "calibration and capture sessions must share the rig"
        t0 = time.time()
        he, track = calibrate_session(cal, cp, seed=P.seed)
        tm = float(np.median(track.t))
        xr, xt = pose_err(he.T_c2cb, gtc.T_c2cb)
        zr, zt = pose_err(he.T_t2m, gtc.T_t2m)
        he_off = (he.time_offset_s + he.clock_drift * tm) - (gtc.clock_offset_s + gtc.clock_drift * tm)
        print(f"  hand-eye ({time.time() - t0:.0f} s, {he.method}, {he.n_poses_used} poses): T_c2cb {xr:.4f} deg {xt * 1e3:.3f} mm; "
              f"T_t2m {zr:.4f} deg {zt * 1e3:.3f} mm; offset err {he_off * 1e3:+.3f} ms; residual rot rmse "
              f"{he.residual_rot_deg['rmse']:.4f} deg, trans rmse {he.residual_trans_m['rmse'] * 1e3:.3f} mm; "
              f"reproj rms median {he.quality['reprojection_rms_px']['median']:.3f} px", flush=True)
        row = {"seed": seed, "X_deg": xr, "X_mm": xt * 1e3, "Z_deg": zr, "Z_mm": zt * 1e3, "he_off_ms": he_off * 1e3}
        t0 = time.time()
        rel, s_cap = vo_pairs(Session(cap), cp, seed=P.seed), Session(cap)
        mc = s_cap.mocap_camera
        print(f"  visual odometry: {len(rel.i)} frame pairs in {time.time() - t0:.0f} s", flush=True)
        G = inv_T(gtp.T_c2m[rel.i]) @ gtp.T_c2m[rel.j]  # ground-truth relative camera motions of the same pairs
        e_vo = rot_angle_deg(np.swapaxes(G[:, :3, :3], 1, 2) @ rel.T[:, :3, :3])
        lag = rel.j - rel.i
        print("  VO rotation error vs ground truth, median (p95) per lag: " + ", ".join(
            f"{L}: {np.median(e_vo[lag == L]):.4f} ({np.quantile(e_vo[lag == L], 0.95):.3f}) deg" for L in np.unique(lag)), flush=True)
        rel_gt = RelPoses(rel.i, rel.j, G, np.ones_like(rel.n_inliers))  # exact motions: equal weights
        # "gt-poses": ground-truth camera motions in place of the VO, the offset estimator's own error
        for label, X, rr in (("calibrated", he.T_c2cb, rel), ("gt", gtp.T_c2cb, rel), ("gt-poses", gtp.T_c2cb, rel_gt)):
            t0 = time.time()
            r = synchronise(rr, s_cap.frame_ids, s_cap.timestamps, mc.t, mc.T, X, cp)
            tm = float(np.median(r.t_device))
            off = (r.offset_s + r.drift * tm) - (gtp.clock_offset_s + gtp.clock_drift * tm)
            er, et, nv, n = tc2m_err(r, gtp)
            what = "gt T_c2cb, gt camera motions instead of VO" if label == "gt-poses" else f"{label} T_c2cb"
            print(f"  sync with {what} ({time.time() - t0:.0f} s): offset {r.offset_s:+.4f} (gt {gtp.clock_offset_s:+.4f}) "
                  f"err {off * 1e3:+.3f} ms; T_c2m median {np.median(er):.4f} deg {np.median(et) * 1e3:.3f} mm, "
                  f"max {er.max():.3f} deg {et.max() * 1e3:.2f} mm on {nv}/{n} valid; peak ratio {r.quality['peak_ratio']}, "
                  f"rot residual median {r.quality['rotation_residual_deg']['median']:.3f} deg", flush=True)
            row |= {f"sync_{label}_ms": off * 1e3, f"tc2m_{label}_deg": float(np.median(er)), f"tc2m_{label}_mm": float(np.median(et)) * 1e3}
        d = depth_figures(cap, a.depth_frames, P.sim.depth_noise_k, cp.registration)
        print(f"  depth registration: median {d['median'] * 1e3:.3f} mm (sensor-noise floor {d['floor_median'] * 1e3:.3f} mm), "
              f"false {d['false']:.3f} %, wrong-surface {d['wrong']:.3f} %, coverage {d['coverage']:.2f} %", flush=True)
        print(f"  depth over the sensor-noise floor (same pixels): false {d['false']:.3f} % vs sensor's own {d['floor_false']:.3f} % "
              f"(excess {d['false'] - d['floor_false']:+.3f} %), wrong-surface {d['wrong']:.3f} % vs {d['floor_wrong']:.3f} % "
              f"(excess {d['wrong'] - d['floor_wrong']:+.3f} %)", flush=True)
        row |= {"depth_med_mm": d["median"] * 1e3, "depth_false_pct": d["false"], "depth_false_excess_pct": d["false"] - d["floor_false"],
                "depth_wrong_pct": d["wrong"]}
        rows.append(row)
    if a.depth_noise_free:  # registration alone: the same simulator with noise-free depth
        seed = a.drift_seed
        cap = simulate(w / f"capture_s{seed}_nonoise", "capture", 30, seed, a.size, write_gt_rgb_depth=True, depth_noise_k=0.0)
        d = depth_figures(cap, a.depth_frames, 0.0, cp.registration)
        print(f"depth registration, noise-free sensor depth: median {d['median'] * 1e3:.3f} mm, false (>1 cm) {d['false']:.3f} %, "
              f"coverage {d['coverage']:.2f} %", flush=True)
    if a.drift:
        seed = a.drift_seed
        n = a.drift_frames or a.capture_frames
        name = f"capture_s{seed}_drift" if n == 240 else f"capture_s{seed}_drift_{n}"
        cap = simulate(w / name, "capture", n, seed, a.size, clock_offset_s=(0.5, 0.5), clock_drift=(4e-4, 4e-4))
        gt = load_ground_truth(cap)
        s_d = Session(cap)
        rel, mc, t = vo_pairs(s_d, cp, seed=P.seed), s_d.mocap_camera, s_d.timestamps
        span, tm = float(np.ptp(t)), float(np.median(t))
        no_prior = cp.model_copy(update={"sync": cp.sync.model_copy(update={"drift_prior": 0.0})})
        for label, prm, on in (("disabled", cp, False), (f"enabled, prior {cp.sync.drift_prior:g}", cp, True),
                               ("enabled, no prior", no_prior, True)):
            r = synchronise(rel, s_d.frame_ids, t, mc.t, mc.T, gt.T_c2cb, prm, estimate_drift=on)
            e = (r.offset_s + r.drift * t) - (gt.clock_offset_s + gt.clock_drift * t)
            off = (r.offset_s + r.drift * tm) - (gt.clock_offset_s + gt.clock_drift * tm)
            print(f"drift {label} ({n} frames, {span:.1f} s): estimated {r.drift:.3e} (gt {gt.clock_drift:.3e}); drift error x span "
                  f"{(r.drift - gt.clock_drift) * span * 1e3:+.3f} ms; offset err at mid {off * 1e3:+.3f} ms; max clock error "
                  f"{np.abs(e).max() * 1e3:.3f} ms; warning: {r.quality.get('warning', 'none')}", flush=True)
    if not rows:
        return
    keys = list(rows[0])
    print("\nsummary\n" + " | ".join(keys))
    for r in rows:
        print(" | ".join(f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in keys))


if __name__ == "__main__":
    main()
