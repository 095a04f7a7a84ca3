"""Fusion acceptance on simulator sessions (issue 8): fused vs refined vs raw, and reliability vs injected frames.

The acceptance set: 3 seeds x 3 built-in objects (mug, can = symmetric, camera) plus one real YCB scan
(``/work/shared/data/ycb/035_power_drill``), 240 frames each at the sensor's 640x480 (``--width 320 --height 240``
gives the quicker, coarser set used until session 5; about 7 min for the ten at 640x480). Each session is
simulated once and annotated once with the per-session flow (imported FoundationPose-style poses and
CoTracker-style tracks, the default parameters; no rrd/MP4), and the flow's fusion inputs (refined poses,
relative edges, canonical model, raw estimates) are kept under ``--root``. Afterwards ``--fuse-only`` re-runs
ONLY the fusion step (``dynopets.fusion.run.fuse_files``) on the stored inputs with the current library and
``params.yaml``, in seconds, so the fusion can be iterated on.

Per session it prints the ratios fused / refined of ATE max, ATE mean (mm and deg) and RPE rotation mean,
fused / raw ATE mean, and the recall / false-positive rate of the down-weighting against the simulator's
injected bad absolute frames (``ground_truth/gt.yaml`` ``events``: ``fp_outlier`` + ``fp_burst`` are bad;
frames in no ``fp_*`` event are good; symmetry flips ``fp_flip`` are geometrically equivalent and counted in
neither), the number of frames in no accepted relative edge and the refined error there (the fusion cannot
change those poses), then a summary of which criteria pass. Errors are ATE/RPE after mapping each estimate to
its symmetry-equivalent pose nearest the truth (``dynopets.metrics.session_eval.nearest_to_truth``; a no-op
for asymmetric objects).

    python benchmarks/bench_fusion_sessions.py                 # simulate + annotate what is missing, then fuse
    python benchmarks/bench_fusion_sessions.py --fuse-only     # only re-fuse the stored inputs (seconds)
    python benchmarks/bench_fusion_sessions.py --fuse-only --resmooth   # re-smooth the stored raw estimates, then fuse
    python benchmarks/bench_fusion_sessions.py --worst 5       # also list the worst fused frames per session
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
YCB = Path("/work/shared/data/ycb")

OBJECTS = ("mug", "can", "camera")
SEEDS = (0, 1, 2)
YCB_OBJ = "035_power_drill"
BOUNDS = {"ate_max": 0.6, "ate_mean": 1.0, "rpe_rot": 1.0, "raw_mean": 0.7, "recall": 0.9, "fp": 0.05}


def session_list(with_ycb: bool) -> list[tuple[str, dict]]:
    out = [(f"{o}_s{s}", {"object_name": o, "seed": s}) for s in SEEDS for o in OBJECTS]
    mesh = YCB / YCB_OBJ / "textured.obj"
    if with_ycb and mesh.exists():
        out.append((f"ycb_{YCB_OBJ}_s0", {"mesh": mesh, "seed": 0}))
    return out


def simulate(root: Path, name: str, spec: dict, frames: int, width: int, height: int) -> Path:
    from dynopets.config import load_params
    from dynopets.sim.simulate import simulate_session

    sp = load_params().sim.model_copy(update={"width": width, "height": height})
    return simulate_session(root / "sessions" / name, sp, frames=frames, seed=spec["seed"],
                            object_name=spec.get("object_name"), mesh=spec.get("mesh"))


def annotate(root: Path, name: str, session: Path) -> Path:
    """Run the flow with its own cache; copy the fusion inputs to ``root/inputs/name``."""
    work = root / "flow" / name
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    doc = yaml.safe_load((ROOT / "params.yaml").read_text())
    doc["flow"].update(cache_dir=str(work / "cache"), write_rrd=False, write_video=False)
    pf = work / "params.yaml"
    pf.write_text(yaml.safe_dump(doc, sort_keys=False))
    env = dict(os.environ, DYNOPETS_CACHE_DIR=str(work / "cache"), PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-m", "dynopets", "annotate", str(session), "--out", str(work / "out"), "--params", str(pf)],
                   check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    store = work / "cache" / "store"
    dst = root / "inputs" / name
    shutil.rmtree(dst, ignore_errors=True)
    for stage in ("absolute", "smooth", "edges", "cad", "fuse"):
        keys = sorted((store / stage).iterdir())
        if len(keys) != 1:
            raise RuntimeError(f"{store / stage}: expected one stage folder, found {len(keys)}")
        shutil.copytree(keys[0], dst / stage)
    shutil.copy(work / "out" / "report.json", dst / "flow_report.json")
    return dst


def evaluate(session: Path, inp: Path, fused_dir: Path, res) -> dict:
    """Accuracy ratios and reliability figures of one fusion output."""
    from dynopets.metrics.session_eval import evaluate_sources, ground_truth_in_model_frame, pose_errors
    from dynopets.session.ground_truth import load_ground_truth
    from tasks.report import load_sources

    d = load_sources(session, inp / "absolute", inp / "smooth", inp / "edges", fused_dir)
    gt = ground_truth_in_model_frame(session, d["frame_index"], None)
    src = {k: d["sources"][k] for k in ("raw", "refined", "fused")}
    from dynopets.absolute.symmetry import SymmetryGroup
    from dynopets.metrics.session_eval import nearest_to_truth

    sym = SymmetryGroup.from_models_info(inp / "cad" / "model" / "models_info.json")
    acc = evaluate_sources(src, gt, sym)
    ev = load_ground_truth(session).events
    fid = res.frame_index
    bad = np.isin(fid, ev.get("fp_outlier", []) + ev.get("fp_burst", []))
    flip = np.isin(fid, ev.get("fp_flip", []))
    good = ~bad & ~flip
    dw = res.downweighted
    et_f, er_f = pose_errors(nearest_to_truth(d["sources"]["fused"], gt, sym), gt)
    et_r, er_r = pose_errors(nearest_to_truth(d["sources"]["refined"], gt, sym), gt)
    from dynopets.relative.edges import RelativeEdges

    ed = RelativeEdges.load(inp / "edges" / "edges.npz")
    linked = np.isin(fid, np.concatenate([ed.i[ed.accepted], ed.j[ed.accepted]]))
    f, r, w = acc["fused"], acc["refined"], acc["raw"]
    return {
        "acc": acc, "fid": fid, "dw": dw, "bad": bad, "good": good, "flip": flip, "level": res.level, "reasons": res.reasons,
        "et": (et_r, et_f), "er": (er_r, er_f),
        "ratio": {
            "max_mm": f["ate_mm"]["max"] / r["ate_mm"]["max"], "max_deg": f["ate_deg"]["max"] / r["ate_deg"]["max"],
            "mean_mm": f["ate_mm"]["mean"] / r["ate_mm"]["mean"], "mean_deg": f["ate_deg"]["mean"] / r["ate_deg"]["mean"],
            "rpe_deg": f["rpe_deg"]["mean"] / r["rpe_deg"]["mean"],
            "raw_mm": f["ate_mm"]["mean"] / w["ate_mm"]["mean"], "raw_deg": f["ate_deg"]["mean"] / w["ate_deg"]["mean"],
        },
        "recall": float(dw[bad].mean()) if bad.any() else float("nan"),
        "fp": float(dw[good].mean()) if good.any() else float("nan"),
        "unlinked": int((~linked).sum()),
        "unlinked_max_mm": float(np.nanmax(np.where(~linked, et_r, np.nan))) if (~linked).any() else float("nan"),
        "n_bad": int(bad.sum()), "n_good": int(good.sum()), "n_flip_dw": int(dw[flip].sum()), "n_flip": int(flip.sum()),
    }


def resmooth(session: Path, inp: Path, params) -> None:
    """Re-run the smooth stage's work (depth check, smoother) on the stored raw estimates with the current library."""
    from dynopets.absolute.depthcheck import smooth_with_depth_check
    from dynopets.absolute.estimates import AbsoluteEstimates
    from dynopets.absolute.outputs import write_result
    from dynopets.absolute.symmetry import SymmetryGroup
    from dynopets.session import Session

    est = AbsoluteEstimates.load(inp / "absolute" / "raw.npz")
    sym = SymmetryGroup.from_models_info(inp / "cad" / "model" / "models_info.json")
    res, check = smooth_with_depth_check(est, params.absolute, sym, Session(session), inp / "cad" / "model" / "model.obj")
    write_result(res, inp / "smooth" / "refined", plot=False, depth_check=check)


def fuse_one(session: Path, inp: Path, params, notes: bool = False) -> tuple[dict, float]:
    from dynopets.fusion.run import fuse_files

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "fusion"
        t0 = time.perf_counter()
        res, _ = fuse_files(inp / "smooth" / "refined" / "refined.npz", out, params.fusion, edges_path=inp / "edges" / "edges.npz",
                            session=session, model=inp / "cad" / "model" / "model.obj",
                            symmetry=inp / "cad" / "model" / "models_info.json")
        dt = time.perf_counter() - t0
        if notes:
            for line in res.notes:
                print(f"   {session.name}: {line}")
        return evaluate(session, inp, Path(tmp), res), dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=ROOT / "data" / "bench_fusion_sessions")
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--fuse-only", action="store_true", help="only re-run fusion on stored inputs")
    ap.add_argument("--resmooth", action="store_true", help="also re-run the smoother on the stored raw estimates first")
    ap.add_argument("--no-ycb", action="store_true")
    ap.add_argument("--only", nargs="*", help="session names to run (default all)")
    ap.add_argument("--params", type=Path, default=None, help="params.yaml for the fusion step (default the project's)")
    ap.add_argument("--worst", type=int, default=0, help="list the N worst fused frames (translation) per session")
    ap.add_argument("--worst-rot", action="store_true", help="rank the worst frames by rotation error")
    ap.add_argument("--notes", action="store_true", help="print the fusion's notes per session (depth anchors, symmetry, LM)")
    a = ap.parse_args()
    from dynopets.config import load_params

    params = load_params(a.params)
    rows = []
    for name, spec in session_list(not a.no_ycb):
        if a.only and name not in a.only:
            continue
        sess = a.root / "sessions" / name
        inp = a.root / "inputs" / name
        if not a.fuse_only:
            if not (sess / "session.yaml").exists():
                t0 = time.perf_counter()
                simulate(a.root, name, spec, a.frames, a.width, a.height)
                print(f"simulated {name} in {time.perf_counter() - t0:.0f} s", flush=True)
            if not (inp / "flow_report.json").exists():
                t0 = time.perf_counter()
                annotate(a.root, name, sess)
                print(f"annotated {name} in {time.perf_counter() - t0:.0f} s", flush=True)
        if not (inp / "flow_report.json").exists():
            print(f"{name}: no stored inputs under {inp} (run without --fuse-only first)")
            continue
        if a.resmooth:
            resmooth(sess, inp, params)
        ev, dt = fuse_one(sess, inp, params, a.notes)
        rows.append((name, ev, dt))
        if a.worst:
            et_r, et_f = ev["et"]
            er_r, er_f = ev["er"]
            order = np.argsort(-np.nan_to_num(er_f if a.worst_rot else et_f))[: a.worst]
            for k in order:
                print(f"   {name} frame {ev['fid'][k]:4d}: fused {et_f[k]:6.2f} mm {er_f[k]:5.2f} deg | refined {et_r[k]:6.2f} mm "
                      f"{er_r[k]:5.2f} deg | level {ev['level'][k]:<10} bad={bool(ev['bad'][k])} {ev['reasons'][k]}")
    hdr = (f"{'session':<26} {'fus max mm/deg':>15} {'ref max mm/deg':>15} {'max ratio':>11} {'mean ratio':>11} "
           f"{'rpe-rot':>7} {'f/raw mean':>11} {'recall':>9} {'fp':>10} {'s':>5}  no-edge frames: n, refined max mm")
    print(hdr)
    ok_all = {k: True for k in BOUNDS}
    passed: list[bool] = []
    for name, ev, dt in rows:
        r, acc = ev["ratio"], ev["acc"]
        rec = f"{ev['recall']:.2f}/{ev['n_bad']}"
        fp = f"{ev['fp']:.3f}/{ev['n_good']}"
        print(f"{name:<26} {acc['fused']['ate_mm']['max']:6.2f}/{acc['fused']['ate_deg']['max']:5.2f}   "
              f"{acc['refined']['ate_mm']['max']:6.2f}/{acc['refined']['ate_deg']['max']:5.2f}   "
              f"{r['max_mm']:.2f}/{r['max_deg']:.2f}   {r['mean_mm']:.2f}/{r['mean_deg']:.2f}   {r['rpe_deg']:5.2f}  "
              f"{r['raw_mm']:.2f}/{r['raw_deg']:.2f}  {rec:>9} {fp:>10} {dt:5.1f}  {ev['unlinked']:3d} {ev['unlinked_max_mm']:6.2f}")
        checks = {
            "ate_max": max(r["max_mm"], r["max_deg"]) <= BOUNDS["ate_max"],
            "ate_mean": max(r["mean_mm"], r["mean_deg"]) <= BOUNDS["ate_mean"],
            "rpe_rot": r["rpe_deg"] <= BOUNDS["rpe_rot"],
            "raw_mean": max(r["raw_mm"], r["raw_deg"]) <= BOUNDS["raw_mean"],
            "recall": not ev["n_bad"] or ev["recall"] >= BOUNDS["recall"],
            "fp": ev["fp"] <= BOUNDS["fp"],
        }
        for k, v in checks.items():
            ok_all[k] &= bool(v)
        failed = [k for k, v in checks.items() if not v]
        passed.append(not failed)
        print(f"{'':<26} {'passes every criterion' if not failed else 'fails: ' + ', '.join(failed)}")
    if rows:
        all_bad = np.concatenate([ev["dw"][ev["bad"]] for _, ev, _ in rows])
        all_good = np.concatenate([ev["dw"][ev["good"]] for _, ev, _ in rows])
        print(f"pooled: recall {all_bad.mean():.3f} of {len(all_bad)} bad frames, fp {all_good.mean():.4f} of {len(all_good)} good frames; "
              f"flips down-weighted {sum(ev['n_flip_dw'] for _, ev, _ in rows)}/{sum(ev['n_flip'] for _, ev, _ in rows)}")
        print(f"{sum(passed)} of {len(passed)} sessions pass every criterion")
        print("criteria over all sessions (bounds " + ", ".join(f"{k} {v}" for k, v in BOUNDS.items()) + "): "
              + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in ok_all.items()))


if __name__ == "__main__":
    main()
