"""Absolute smoother acceptance on simulated sessions, plus its speed.

For each session (simulated if missing; the FoundationPose-style estimates do not
depend on the image size, so 320x240 is used): import ``ob_in_cam``, smooth with
the project's parameters (and, for comparison, with white measurement noise
``meas_corr_time_s = 0``), and print against ground truth

* ATE (mean translation error) and mean rotation error, refined / raw, on frames
  the raw estimate did not get grossly wrong (injected ``fp_outlier``/``fp_burst``
  excluded from the raw means);
* RPE rotation (frame-to-frame) refined / raw;
* frames worse than raw by > 1 mm / > 0.5 deg (raw grossly wrong excluded) and the worst excess;
* recall / precision of the rejected frames against the injected outliers and bursts;
* symmetry flips (``fp_flip``) remapped / rejected;
* smoothing time (wall and process CPU) for the session.

    python benchmarks/bench_absolute_smoother.py [--root /tmp/dynopets-bench-abs] [--specs mug:0 can:1 ...] [--depth-check]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dynopets.absolute.depthcheck import smooth_with_depth_check
from dynopets.absolute.estimates import AbsoluteEstimates
from dynopets.absolute.evaluate import evaluate_against_gt
from dynopets.absolute.importers import import_foundationpose
from dynopets.absolute.smoother import smooth_estimates
from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.absolute.synthetic import smooth_motion
from dynopets.config import load_params
from dynopets.session import Session
from dynopets.session.ground_truth import load_ground_truth

SPECS = ["mug:0", "can:1", "bowl:2", "box:3", "camera:4", "bottle:5", "laptop:6", "mug:10", "can:11", "bowl:12"]


def session(root: Path, obj: str, seed: int, frames: int) -> Path:
    out = root / f"{obj}_s{seed}"
    if not (out / "ground_truth" / "gt.yaml").exists():
        from dynopets.sim.simulate import simulate_session

        sp = load_params().sim.model_copy(update={"width": 320, "height": 240})
        print(f"  simulating {out} ...", flush=True)
        simulate_session(out, sp, frames=frames, seed=seed, object_name=obj)
    return out


def run(sess: Path, sp, depth: bool = False) -> tuple[dict, object]:
    """Import, (optionally) depth-check with the simulator's model (the mesh the simulated FoundationPose used), smooth, evaluate."""
    P = load_params().absolute
    s = Session(sess)
    gt = load_ground_truth(sess)
    est, _ = import_foundationpose(s.root / s.meta.estimates.foundationpose, s.frame_ids, s.timestamps, P.imports)
    sym = SymmetryGroup.from_info(gt.extra.get("models_info", {}))
    t0, c0 = time.perf_counter(), time.process_time()
    model = next((sess / "ground_truth" / "model").glob("model.*[!l]")) if depth else None  # .ply / .obj, not .mtl
    res, _ = smooth_with_depth_check(est, P.model_copy(update={"smoother": sp}), sym, s, model)
    f = evaluate_against_gt(res, sess, sym)
    f["wall_s"], f["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    return f, res


def speed_synthetic(sp, n: int = 500) -> None:
    t, G = smooth_motion(n, 15.0, seed=0)
    est = AbsoluteEstimates(np.arange(n), t, G, np.ones(n), np.ones(n, bool), "synthetic")
    walls, cpus = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        smooth_estimates(est, sp)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    print(f"speed: smoothing {n} frames (synthetic, no outliers): wall {min(walls):.3f} s, CPU {min(cpus):.3f} s (best of 3)")


def nees_check(runs: int = 10, n: int = 100) -> None:
    """Consistency of the reported covariances when the estimator's error is correlated (AR(1))."""
    from dynopets.absolute.rts import log3
    from dynopets.absolute.smoother import measurement_cov, noise_model
    from dynopets.absolute.synthetic import simulate_cv
    from dynopets.absolute.config import SmootherParams

    p = SmootherParams(sigma_acc=0.3, sigma_ang_acc=1.0, meas_sigma_t_m=(0.002, 0.003, 0.005), meas_sigma_rot_deg=1.5,
                       init_sigma_v=0.1, init_sigma_w=0.5, meas_corr_time_s=0.4, meas_white_frac=0.3)
    Rm, nm = measurement_cov(np.ones(1), p)[0], noise_model(p)
    for name, q in (("coloured model", p), ("white model", p.model_copy(update={"meas_corr_time_s": 0.0}))):
        nees, err = [], []
        for s in range(runs):
            sy = simulate_cv(n, 1 / 15, p.sigma_ang_acc**2, p.sigma_acc**2, Rm, s, sigma_w0=0.5, sigma_v0=0.1, tau=0.4, Sb=nm.Sb)
            r = smooth_estimates(AbsoluteEstimates(np.arange(n), sy.t, sy.T_meas, np.ones(n), np.ones(n, bool), "cv"), q)
            for k in range(n):
                e = np.r_[log3(r.T_refined[k, :3, :3].T @ sy.T_true[k, :3, :3]), sy.T_true[k, :3, 3] - r.T_refined[k, :3, 3]]
                nees.append(e @ np.linalg.solve(r.cov[k, :6, :6], e))
                err.append(np.linalg.norm(e[3:]))
        print(f"NEES on correlated-error data ({runs} x {n} frames drawn from the 18-state model): {name}: "
              f"mean NEES {np.mean(nees):.2f} (consistent = 6), mean position error {1e3 * np.mean(err):.2f} mm")


def figure(sess: Path, res, path: Path) -> None:
    """Raw vs refined error over time with injected events and flags (matplotlib PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dynopets.absolute.evaluate import pose_errors

    gt = load_ground_truth(sess)
    sym = SymmetryGroup.from_info(gt.extra.get("models_info", {}))
    pos = {int(f): i for i, f in enumerate(gt.frame_index)}
    G = gt.T_o2c[[pos[int(f)] for f in res.frame_index]]
    te0, re0 = pose_errors(res.T_raw, G, sym)
    te1, re1 = pose_errors(res.T_refined, G, sym)
    t = res.t - res.t[0]
    fi = res.frame_index
    fig, ax = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for a, e0, e1, unit, scale in ((ax[0], te0, te1, "mm", 1e3), (ax[1], re0, re1, "deg", 1.0)):
        a.semilogy(t, np.maximum(e0 * scale, 1e-2), ".", ms=3, color="0.6", label="raw (FoundationPose-style)")
        a.semilogy(t, np.maximum(e1 * scale, 1e-2), "-", lw=1, color="C0", label="refined")
        for kind, c in (("fp_outlier", "r"), ("fp_burst", "m"), ("fp_flip", "g")):
            m = np.isin(fi, gt.events.get(kind, []))
            a.plot(t[m], np.maximum(e0[m] * scale, 1e-2), "o", mfc="none", color=c, ms=5, label=f"injected {kind}")
        rej = (res.flags & 2) > 0
        a.plot(t[rej], np.full(rej.sum(), 0.02), "|", color="r", ms=8, label="rejected")
        a.set_ylabel(f"error vs GT ({unit})")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7, ncol=3, loc="upper right")
    ax[1].set_xlabel("time (s)")
    fig.suptitle(f"{sess.name}: raw vs refined (symmetry-aware errors)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"figure: {path}")


def ar_sweep(sess: Path, coeffs=(0.0, 0.5, 0.7, 0.85, 0.95), seeds=(0, 1, 2)) -> None:
    """ATE ratio vs the lag-one correlation of the estimator's jitter (the simulator's own error model).

    The simulator's FoundationPose error model (``dynopets.sim.estimators.foundationpose``) is
    re-drawn on the session's true trajectory with ``fp_ar_coeff`` varied and no outliers; the
    smoother uses the matching correlation time ``tau = -dt / ln(a)`` (white model for a = 0); the
    white fraction stays at ``sim.fp_white_frac`` (the smoother's ``meas_white_frac`` from params).
    """
    from dynopets.sim.estimators import foundationpose

    gt = load_ground_truth(sess)
    P = load_params()
    print(f"AR sweep on {sess.name}'s true trajectory (no outliers), ATE / rotation / RPE-rot ratios:")
    for a in coeffs:
        sp = P.sim.model_copy(update={"fp_ar_coeff": a, "fp_outlier_rate": 0.0, "fp_bursts": 0})
        tau = -1.0 / (15.0 * np.log(a)) if a > 0 else 0.0
        q = P.absolute.smoother.model_copy(update={"meas_corr_time_s": tau})
        r = []
        for sd in seeds:
            T, _ = foundationpose(gt.T_o2c, np.ones(len(gt.T_o2c)), sp, np.random.default_rng(sd), [], [])
            est = AbsoluteEstimates(gt.frame_index, gt.t_device, T, np.ones(len(T)), np.ones(len(T), bool), "sim")
            res = smooth_estimates(est, q)
            te0 = np.linalg.norm(T[:, :3, 3] - gt.T_o2c[:, :3, 3], axis=1)
            te1 = np.linalg.norm(res.T_refined[:, :3, 3] - gt.T_o2c[:, :3, 3], axis=1)
            from dynopets.absolute.evaluate import pose_errors, rpe_rotation_deg

            _, re0 = pose_errors(T, gt.T_o2c)
            _, re1 = pose_errors(res.T_refined, gt.T_o2c)
            r.append((te1.mean() / te0.mean(), re1.mean() / re0.mean(),
                      np.nanmean(rpe_rotation_deg(res.T_refined, gt.T_o2c)) / np.nanmean(rpe_rotation_deg(T, gt.T_o2c))))
        m = np.mean(r, axis=0)
        print(f"  fp_ar_coeff {a:4.2f} (tau {tau:5.3f} s): ATE {m[0]:.3f}  rot {m[1]:.3f}  RPE-rot {m[2]:.3f}  (mean of {len(seeds)} draws)")


def white_sweep(sess: Path, fracs=(0.0, 0.3, 0.5, 0.7, 0.85, 1.0), seeds=(0, 1, 2)) -> None:
    """ATE ratio vs the white fraction of the estimator's error (``sim.fp_white_frac``), smoother matched.

    Same re-draw as :func:`ar_sweep`, with ``fp_ar_coeff`` at its default and the smoother's
    ``meas_white_frac`` set to the simulated fraction (white model for 1.0).
    """
    from dynopets.absolute.evaluate import pose_errors, rpe_rotation_deg
    from dynopets.sim.estimators import foundationpose

    gt = load_ground_truth(sess)
    P = load_params()
    print(f"white-fraction sweep on {sess.name}'s true trajectory (no outliers), refined/raw ratios:")
    for f in fracs:
        sp = P.sim.model_copy(update={"fp_white_frac": f, "fp_outlier_rate": 0.0, "fp_bursts": 0})
        upd = {"meas_white_frac": f} if f < 1.0 else {"meas_corr_time_s": 0.0}
        q = P.absolute.smoother.model_copy(update=upd if f > 0 else {"meas_white_frac": 0.05})
        r = []
        for sd in seeds:
            T, _ = foundationpose(gt.T_o2c, np.ones(len(gt.T_o2c)), sp, np.random.default_rng(sd), [], [])
            est = AbsoluteEstimates(gt.frame_index, gt.t_device, T, np.ones(len(T)), np.ones(len(T), bool), "sim")
            res = smooth_estimates(est, q)
            te0, re0 = pose_errors(T, gt.T_o2c)
            te1, re1 = pose_errors(res.T_refined, gt.T_o2c)
            r.append((te1.mean() / te0.mean(), re1.mean() / re0.mean(),
                      np.nanmean(rpe_rotation_deg(res.T_refined, gt.T_o2c)) / np.nanmean(rpe_rotation_deg(T, gt.T_o2c)),
                      np.mean(te1 - te0 > 1e-3)))
        m = np.mean(r, axis=0)
        print(f"  fp_white_frac {f:4.2f}: ATE {m[0]:.3f}  rot {m[1]:.3f}  RPE-rot {m[2]:.3f}  "
              f"frames worse by > 1 mm {100 * m[3]:.1f} %  (mean of {len(seeds)} draws)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=Path("/tmp/dynopets-bench-abs"))
    ap.add_argument("--specs", nargs="*", default=SPECS, help="object:seed pairs")
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--json", type=Path, default=None, help="also write all figures as JSON")
    ap.add_argument("--figure", type=Path, default=None, help="PNG of raw vs refined errors of the first session")
    ap.add_argument("--ar-sweep", action="store_true", help="also sweep the jitter correlation on the first session")
    ap.add_argument("--white-sweep", action="store_true", help="also sweep the white fraction of the error on the first session")
    ap.add_argument("--depth-check", action="store_true", help="also run the smoother after the depth check (the smooth stage's default)")
    args = ap.parse_args()
    P = load_params().absolute.smoother
    variants = {"coloured (params.yaml)": (P, False), "white noise model": (P.model_copy(update={"meas_corr_time_s": 0.0}), False)}
    if args.depth_check:
        variants["coloured + depth check"] = (P, True)
    speed_synthetic(P)
    nees_check()
    rows, allf = [], {}
    for spec in args.specs:
        obj, seed = spec.split(":")
        sess = session(args.root, obj, int(seed), args.frames)
        for name, (sp, dc) in variants.items():
            f, res = run(sess, sp, dc)
            allf[f"{spec} {name}"] = f
            rows.append((spec, name, f))
            if args.figure is not None and spec == args.specs[0] and sp is P and not dc:
                figure(sess, res, args.figure)
    hdr = (f"{'session':<10} {'model':<22} {'ATE raw':>8} {'ref/raw':>7} {'rot/raw':>7} {'RPEr/raw':>8} "
           f"{'>1mm':>5} {'>.5deg':>6} {'maxexc':>11} {'inj':>4} {'flag':>4} {'recall':>6} {'prec':>5} "
           f"{'flips rem/rej':>13} {'wall s':>6} {'cpu s':>6}")
    print(hdr)
    for spec, name, f in rows:
        print(f"{spec:<10} {name:<22} {f['ate_raw_mm']:7.2f}mm {f['ate_ratio']:7.3f} {f['rot_ratio']:7.3f} "
              f"{f['rpe_rot_ratio']:8.3f} {f['worse_1mm_frames']:5d} {f['worse_05deg_frames']:6d} "
              f"{f['worst_excess_mm']:4.1f}mm/{f['worst_excess_deg']:3.1f}d {f['injected_outliers']:4d} {f['flagged']:4d} "
              f"{f['recall']:6.3f} {f['precision']:5.3f} {f['flips_remapped']:>5d}/{f['flips_rejected']:<3d}of{f['flips']:<3d} "
              f"{f['wall_s']:6.2f} {f['cpu_s']:6.2f}")
    for name in variants:
        fs = [f for _, n, f in rows if n == name]
        inj = sum(f["injected_outliers"] for f in fs)
        hit = sum(round(f["recall"] * f["injected_outliers"]) for f in fs if f["injected_outliers"])
        flg = sum(f["flagged"] for f in fs)
        print(f"{name}: mean ATE ratio {np.mean([f['ate_ratio'] for f in fs]):.3f}, mean RPE-rot ratio "
              f"{np.mean([f['rpe_rot_ratio'] for f in fs]):.3f}, pooled recall {hit / max(inj, 1):.3f} "
              f"({hit}/{inj}), pooled precision {hit / max(flg, 1):.3f} ({hit}/{flg}), flips remapped "
              f"{sum(f['flips_remapped'] for f in fs)}/{sum(f['flips'] for f in fs)}, frames worse >1 mm "
              f"{sum(f['worse_1mm_frames'] for f in fs)}/{sum(f['non_gross_frames'] for f in fs)}, >0.5 deg "
              f"{sum(f['worse_05deg_frames'] for f in fs)}")
    if args.ar_sweep:
        obj, seed = args.specs[0].split(":")
        ar_sweep(session(args.root, obj, int(seed), args.frames))
    if args.white_sweep:
        obj, seed = args.specs[0].split(":")
        white_sweep(session(args.root, obj, int(seed), args.frames))
    if args.json:
        args.json.write_text(json.dumps(allf, indent=1))


if __name__ == "__main__":
    main()
