"""Accuracy of ``scene_gt_info.visib_fract`` against exact visibility, and the docs figures.

Exact reference:
- ``--source sim``: the simulator's exact masks (``ground_truth/masks/``, the hand occludes the
  object) give the visible pixels; the denominator is the full silhouette of the ground-truth model
  in the ground-truth pose on the 3x canvas (BOP's ``px_count_all``). The export uses the
  ground-truth poses as annotation, so only the depth-based visibility test is measured.
- ``--source box``: the hand-built box/plane scene of the tests with its analytic visibility.

    python benchmarks/bench_release_visibility.py [--source sim|box] [--frames 60] [--figures docs/figures]
    python benchmarks/bench_release_visibility.py --cases mug:0:58 can:1:38 bottle:2:38 camera:3:38 bowl:4:38

Prints the mean / 95th percentile / max absolute error of visib_fract (acceptance: every frame
within 0.02). ``--cases OBJECT:SEED:FRAMES ...`` runs several simulated sessions and prints the
worst case.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def _sim(root: Path, frames: int, seed: int, scale: float, obj: str | None = None):
    from dynopets.config import load_params
    from dynopets.release.model import load_object_model
    from dynopets.release.sequence import SequenceAnnotation
    from dynopets.release.visibility import ModelRenderer
    from dynopets.session.ground_truth import load_ground_truth
    from dynopets.sim.simulate import simulate_session

    sp = load_params().sim
    sp = sp.model_copy(update={"width": int(640 * scale), "height": int(480 * scale)})
    sess = simulate_session(root / f"vis_sim_{frames}_{seed}_{sp.width}_{obj or 'default'}", sp, frames=frames,
                            seed=seed, object_name=obj)
    gt = load_ground_truth(sess)
    model = load_object_model(gt.root / gt.model_file, 1)
    seq = SequenceAnnotation(sess, gt.T_o2c, np.ones(len(gt.T_o2c), bool), model, gt.T_c2m, None, gt.T_c2cb)
    ren = ModelRenderer(model)
    K = seq.sess.K_rgb
    size = (seq.sess.meta.sensor.rgb.height, seq.sess.meta.sensor.rgb.width)
    ref = np.full(len(gt.T_o2c), np.nan)
    for i, fid in enumerate(gt.frame_index):
        m = cv2.imread(str(gt.root / "masks" / f"{int(fid):06d}.png"), cv2.IMREAD_GRAYSCALE)
        n_all = ren.render(gt.T_o2c[i], K, size).px_count_all
        if m is not None and n_all > 0:
            ref[i] = (m > 127).sum() / n_all
    return seq, ref


def _box(root: Path, frames: int, seed: int, scale: float, obj: str | None = None):
    from release_scene import analytic_counts, write_box_session

    from dynopets.release.model import load_object_model
    from dynopets.release.sequence import SequenceAnnotation

    truth = write_box_session(root / f"vis_box_{frames}_{seed}", n=frames, seed=seed, name="boxvis", scale=scale)
    seq = SequenceAnnotation(root / f"vis_box_{frames}_{seed}", truth["T_o2c"], np.ones(frames, bool),
                             load_object_model(truth["model_dir"], 1), truth["T_c2m"])
    c = [analytic_counts(truth["T_o2c"][i], truth["x_occ"][i], scale) for i in range(frames)]
    return seq, np.array([v / a if a else np.nan for a, _, v in c])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--source", choices=["auto", "sim", "box"], default="auto")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale", type=float, default=0.5, help="image size: scale x 640x480")
    ap.add_argument("--root", type=Path, default=Path("data/bench"))
    ap.add_argument("--object", default=None, help="simulator object (default: the simulator's)")
    ap.add_argument("--method", choices=["hysteresis", "bop"], default=None, help="override release.visib_method")
    ap.add_argument("--figures", type=Path, default=None, help="write release_frame.png and release_visibility.png here")
    ap.add_argument("--cases", nargs="+", default=None, metavar="OBJECT:SEED:FRAMES",
                    help="several simulated sessions (overrides --source/--object/--seed/--frames)")
    a = ap.parse_args()
    if a.cases:
        worst = []
        for c in a.cases:
            obj, seed, frames = c.split(":")
            print(f"--- {obj}, seed {seed}, {frames} frames")
            worst.append((run(a, "sim", obj, int(seed), int(frames)), c))
        print(f"worst per-frame |error| over {len(worst)} sessions: {max(worst)[0]:.4f} ({max(worst)[1]}); "
              f"all within 0.02: {all(w <= 0.02 for w, _ in worst)}")
        return
    run(a, a.source, a.object, a.seed, a.frames)


def run(a, src: str, obj: str | None, seed: int, frames: int) -> float:
    """Export one session and print its visib_fract errors; returns the max |error|."""
    from dynopets.release.bop_json import read_bop_scene
    from dynopets.release.export import export_release
    from dynopets.release.figures import plot_frame, plot_visibility

    if src == "auto":
        try:
            import dynopets.sim.simulate  # noqa: F401

            src = "sim"
        except ImportError:
            src = "box"
    seq, ref = (_sim if src == "sim" else _box)(a.root, frames, seed, a.scale if src == "sim" else 2 * a.scale, obj)
    out = a.root / f"vis_release_{src}"
    from dynopets.config import load_params

    rp = load_params().release
    if a.method:
        rp = rp.model_copy(update={"visib_method": a.method})
    print(f"visib_method {rp.visib_method}, delta {rp.visib_delta_mm} mm, delta_low {rp.visib_delta_low_mm} mm")
    export_release([seq], out, rp, formats=("bop",))
    sc = read_bop_scene(out / "bop" / "test" / "000001")
    vf = np.array([sc.gt_info[int(i)][0]["visib_fract"] if sc.gt_info[int(i)] else np.nan for i in sc.im_ids])
    ok = np.isfinite(ref) & np.isfinite(vf)
    err = np.abs(vf[ok] - ref[ok])
    print(f"source {src}: {ok.sum()} frames, visib_fract |error| mean {err.mean():.4f}, p95 {np.percentile(err, 95):.4f}, "
          f"max {err.max():.4f}; frames above 0.02: {(err > 0.02).sum()} (signed mean {np.mean(vf[ok] - ref[ok]):+.4f})")
    print(f"mean visib_fract: export {vf[ok].mean():.3f}, reference {ref[ok].mean():.3f}")
    others = {}
    if rp.visib_method != "bop":  # the plain BOP test on the same data, for comparison
        export_release([seq], a.root / f"vis_release_{src}_bop", rp.model_copy(update={"visib_method": "bop"}),
                       formats=("bop",))
        sb = read_bop_scene(a.root / f"vis_release_{src}_bop" / "bop" / "test" / "000001")
        vb = np.array([sb.gt_info[int(i)][0]["visib_fract"] if sb.gt_info[int(i)] else np.nan for i in sb.im_ids])
        eb = np.abs(vb[ok] - ref[ok])
        print(f"plain BOP test on the same data: |error| mean {eb.mean():.4f}, p95 {np.percentile(eb, 95):.4f}, "
              f"max {eb.max():.4f} (signed mean {np.mean(vb[ok] - ref[ok]):+.4f})")
        others["visib_fract, plain BOP test (calc_gt_info)"] = vb
    if a.figures is not None:
        k = int(np.nanargmin(np.where(ok, ref, np.inf)))  # the most occluded frame
        plot_frame(out, 1, int(sc.im_ids[k]), a.figures / "release_frame.png")
        plot_visibility(out, 1, a.figures / "release_visibility.png", ref, others=others,
                        label=f"visib_fract, {rp.visib_method} test")
        print(f"figures written to {a.figures}")
    return float(err.max())


if __name__ == "__main__":
    main()
