"""End-to-end throughput (and peak memory) of `dynopets annotate`.

Simulates a session (default 500 frames at 640x480) and runs the per-session
flow on a fresh cache, once with imported estimates (FoundationPose-style poses
and CoTracker-style tracks) and once with the built-in estimator and tracker.
Prints frames/s per mode for the whole `dynopets annotate` process (wall clock, the acceptance
figure of issue 8) and its split: start-up (process creation to the flow's first line:
interpreter, imports, the local Prefect API), the flow itself, and the tail (export of the
artifact folder, process exit); then the per-stage compute times and the accuracy table.

    python benchmarks/bench_annotate.py [--frames 500] [--modes imported builtin] [--object mug] [--with-mocap]
                                        [--root DIR] [--fresh-prefect]

Every run uses a fresh cache folder (stage store and Prefect home). The Prefect home is seeded
from this machine's migrated template database (tasks/_server.py) unless --fresh-prefect, which
measures the very first run on a machine (no template: Prefect migrates its database).

Each run is bracketed by a machine probe (a 10M-iteration Python loop in a fresh interpreter, printed
before and after; with the share of CPU time the hypervisor took as steal during the run): this shared
machine's speed drifts by up to 2.3x, so figures are comparable only alternated.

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


def machine_probe_s() -> float:
    """Seconds of a 10M-iteration empty Python loop in a fresh interpreter: this machine's speed of the moment.

    The shared 2-core machine drifts by up to 1.7x within an hour (0.32 s to 0.55 s for this loop),
    so every throughput figure is printed with the probe taken just before and after its run.
    """
    code = "import time\nt = time.perf_counter()\nfor _ in range(10_000_000):\n    pass\nprint(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)


def cpu_counters() -> list[int] | None:
    """The machine's CPU time counters (``/proc/stat`` line ``cpu``: user ... steal, in ticks), or None off Linux."""
    try:
        with open("/proc/stat") as fh:
            return [int(x) for x in fh.readline().split()[1:9]]
    except (OSError, ValueError):
        return None


def steal_share(c0: list[int] | None, c1: list[int] | None) -> str:
    """Share of the machine's CPU time the hypervisor took (steal) between two :func:`cpu_counters`."""
    if c0 is None or c1 is None or sum(c1) <= sum(c0):
        return "n/a"
    d = [b - a for a, b in zip(c0, c1)]
    return f"{100 * d[7] / sum(d):.1f} %"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--object", default="mug")
    ap.add_argument("--modes", nargs="+", default=["imported", "builtin"])
    ap.add_argument("--root", type=Path, default=ROOT / "data" / "bench")
    ap.add_argument("--fresh-prefect", action="store_true",
                    help="no template Prefect database (the first run on a fresh machine)")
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
        if a.fresh_prefect:
            env["DYNOPETS_PREFECT_TEMPLATE_DIR"] = str(work / "no-template")
        probe0 = machine_probe_s()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        c0 = cpu_counters()
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "dynopets", "annotate", str(sess), "--out", str(work / "out"), "--params", str(pf), *extra],
                       check=True, env=env, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        c1 = cpu_counters()
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # every process of the run (server, workers, ffmpeg) was waited for
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        probe1 = machine_probe_s()
        rep = json.loads((work / "out" / "report.json").read_text())
        n = rep["n_frames"]
        tot = rep["timing"]["total"]
        flow_s, start_s = tot["wall_s"], tot.get("flow_started_after_s")
        split = "" if start_s is None else f" = start-up {start_s:.1f} + flow {flow_s:.1f} + export/exit {wall - start_s - flow_s:.1f}"
        print(f"\n== {mode}: {n} frames in {wall:.1f} s (whole process{split}) = {n / wall:.1f} frames/s; "
              f"flow alone {n / flow_s:.1f} frames/s; CPU {cpu:.1f} s (user + system, all processes); peak RSS of children so far {peak:.0f} MB; "
              f"load average {os.getloadavg()[0]:.2f} at the end; Prefect {'fresh (no template)' if a.fresh_prefect else 'template-seeded'}; "
              f"machine probe (10M-iteration loop) {probe0:.2f} s before, {probe1:.2f} s after; "
              f"hypervisor steal {steal_share(c0, c1)} of the machine's CPU time during the run")
        for k, v in rep["timing"].items():
            if k != "total":
                print(f"   {k:<12} compute {v['compute_s']} s, waited {v['wall_s']} s")
        from dynopets.cli.annotate_cmds import accuracy_lines

        print("\n".join("   " + line for line in accuracy_lines(rep)))


if __name__ == "__main__":
    main()
