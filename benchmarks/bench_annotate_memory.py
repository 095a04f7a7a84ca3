"""Peak memory of `dynopets annotate` against session length (issue 8: flat in session length).

Simulates sessions of each length (same seed and object, default 500 and 2000 frames) and runs the
per-session flow on each with a fresh stage store, in a child process whose whole process tree
(the flow, its Prefect ephemeral server, render workers) is sampled every 0.2 s with psutil. Prints
the peak RSS of the tree and of the flow process alone per length, and the ratios to the first length.

    python benchmarks/bench_annotate_memory.py [--frames 500 2000] [--width 320 --height 240] [--mode imported]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import yaml

ROOT = Path(__file__).resolve().parents[1]


def peak_rss(cmd: list[str], env: dict[str, str], every_s: float = 0.2) -> tuple[float, float, float, int]:
    """Run ``cmd``; return (peak tree RSS MB, peak main-process RSS MB, wall s, return code)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    p = psutil.Process(proc.pid)
    peak_tree = peak_main = 0.0
    err: list[bytes] = []
    drain = threading.Thread(target=lambda: err.append(proc.stderr.read()), daemon=True)  # type: ignore[union-attr]
    drain.start()
    while proc.poll() is None:
        try:
            main = p.memory_info().rss
            tree = main + sum(c.memory_info().rss for c in p.children(recursive=True) if c.is_running())
        except psutil.Error:
            tree = main = 0
        peak_tree, peak_main = max(peak_tree, tree / 2**20), max(peak_main, main / 2**20)
        time.sleep(every_s)
    drain.join()
    if proc.returncode:
        sys.stderr.write(b"".join(err).decode(errors="replace")[-4000:])
    return peak_tree, peak_main, time.perf_counter() - t0, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[500, 2000])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--object", default="mug")
    ap.add_argument("--mode", choices=["imported", "builtin"], default="imported")
    ap.add_argument("--root", type=Path, default=ROOT / "data" / "bench")
    a = ap.parse_args()
    py = sys.executable
    rows = []
    for n in a.frames:
        sess = a.root / f"memory_{a.object}_{n}_{a.width}x{a.height}_{a.seed}"
        if not (sess / "ground_truth").exists():
            subprocess.run([py, "-m", "dynopets", "simulate", str(sess), "--frames", str(n), "--seed", str(a.seed),
                            "--object", a.object, "--width", str(a.width), "--height", str(a.height)], check=True)
        work = a.root / f"memory_run_{n}"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        doc = yaml.safe_load((ROOT / "params.yaml").read_text())
        doc["flow"]["cache_dir"] = str(work / "cache")
        if a.mode == "builtin":
            doc["flow"]["absolute_source"] = "builtin"
            doc["flow"]["tracks_source"] = "builtin"
        pf = work / "params.yaml"
        pf.write_text(yaml.safe_dump(doc, sort_keys=False))
        env = dict(os.environ, DYNOPETS_CACHE_DIR=str(work / "cache"))
        tree, main_, wall, rc = peak_rss([py, "-m", "dynopets", "annotate", str(sess), "--out", str(work / "out"),
                                          "--params", str(pf)], env)
        if rc:
            raise SystemExit(f"annotate failed on {sess} (exit {rc})")
        rows.append((n, tree, main_, wall))
        print(f"{n:5d} frames: peak RSS tree {tree:7.1f} MB, flow process {main_:7.1f} MB, wall {wall:6.1f} s", flush=True)
    n0, t0, m0, _ = rows[0]
    for n, tree, main_, _ in rows[1:]:
        print(f"ratio {n}/{n0} frames: tree {tree / t0:.3f}, flow process {main_ / m0:.3f} (target <= 1.3)")


if __name__ == "__main__":
    main()
