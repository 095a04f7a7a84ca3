"""End-to-end throughput (and peak memory) of `dynopets annotate`.

Simulates a session (default 500 frames at 640x480) and runs the per-session
flow on a fresh cache, once with imported estimates (FoundationPose-style poses
and CoTracker-style tracks) and once with the built-in estimator and tracker.
Prints frames/s per mode, the per-stage compute times and the accuracy table.

    python benchmarks/bench_annotate.py [--frames 500] [--modes imported builtin] [--object mug] [--with-mocap]

Sessions are reused when present under --root. Without --with-mocap the flow has no calibration, so the
clock sync / VO stage does not run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--object", default="mug")
    ap.add_argument("--modes", nargs="+", default=["imported", "builtin"])
    ap.add_argument("--root", type=Path, default=ROOT / "data" / "bench")
    ap.add_argument("--with-mocap", action="store_true",
                    help="also simulate a calibration session of the same rig and pass it (adds hand-eye, VO clock sync, T_c2m)")
    a = ap.parse_args()
    sess = a.root / f"annotate_{a.object}_{a.frames}_{a.seed}"
    if not (sess / "ground_truth").exists():
        subprocess.run([sys.executable, "-m", "dynopets", "simulate", str(sess), "--frames", str(a.frames), "--seed", str(a.seed),
                        "--object", a.object, "--rig-seed", str(a.seed)], check=True)
    extra: list[str] = []
    if a.with_mocap:
        calib = a.root / f"annotate_calib_{a.seed}"
        if not (calib / "ground_truth").exists():
            subprocess.run([sys.executable, "-m", "dynopets", "simulate", str(calib), "--kind", "calibration", "--frames", "120",
                            "--seed", str(100 + a.seed), "--rig-seed", str(a.seed)], check=True)
        extra = ["--calibration-session", str(calib)]
    for mode in a.modes:
        work = a.root / f"annotate_run_{mode}"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        doc = yaml.safe_load((ROOT / "params.yaml").read_text())
        doc["flow"]["cache_dir"] = str(work / "cache")
        if mode == "builtin":
            doc["flow"]["absolute_source"] = "builtin"
            doc["flow"]["tracks_source"] = "builtin"
        pf = work / "params.yaml"
        pf.write_text(yaml.safe_dump(doc, sort_keys=False))
        env = dict(os.environ, DYNOPETS_CACHE_DIR=str(work / "cache"))
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "dynopets", "annotate", str(sess), "--out", str(work / "out"), "--params", str(pf), *extra],
                       check=True, env=env, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        rep = json.loads((work / "out" / "report.json").read_text())
        n = rep["n_frames"]
        print(f"\n== {mode}: {n} frames in {wall:.1f} s (process, incl. Prefect start-up) = {n / wall:.1f} frames/s; "
              f"flow total {rep['timing']['total']['wall_s']:.1f} s = {n / rep['timing']['total']['wall_s']:.1f} frames/s; "
              f"peak RSS of children so far {peak:.0f} MB")
        for k, v in rep["timing"].items():
            if k != "total":
                print(f"   {k:<12} compute {v['compute_s']} s")
        from dynopets.cli.annotate_cmds import accuracy_lines

        print("\n".join("   " + line for line in accuracy_lines(rep)))


if __name__ == "__main__":
    main()
