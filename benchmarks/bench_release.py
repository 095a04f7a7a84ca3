"""Release flow scale-out: simulated sessions on a Dask LocalCluster with 1 vs 2 workers.

What is measured (each worker count gets a fresh stage store, so nothing is served from cache):

- the ``release`` flow (annotate only, ``export=False``) over the same sessions, on a Dask
  ``LocalCluster`` that is started and warmed (every worker has imported the flow) BEFORE the
  clock starts, with one Prefect API server shared by the run and all session processes
  (``flows.release.prefect_api``), so cluster and API start-up are not in the figure;
- wall time per worker count and the speed-up ``wall(1) / wall(2)`` (target >= 1.7x on 2 cores);
- per session (child ``dynopets annotate`` process tree, RSS sampled every 0.25 s): peak RSS,
  wall time, the flow's own time (``report.json`` timing) and the fixed overhead
  ``overhead = wall - flow`` (interpreter, imports, flow-run creation, artifact export);
- throughput in frames/s, and an estimate for the paper's release (175 sessions x ~500 frames)
  from the measured per-frame cost, per-session overhead and parallel efficiency (formula printed).

The machine load (1-min average) is printed before each run: the figure is only meaningful on a
quiet machine. Defaults: 8 sessions x 80 frames at 320x240 (simulation ~1 min per session, each
run ~5-8 min on 1 worker); use ``--sessions 2 --frames 30`` while developing.

    python benchmarks/bench_release.py [--sessions 8] [--frames 80] [--workers 1 2] [--root DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OBJECTS = ["mug", "bottle", "bowl", "can", "box", "laptop", "camera"]
PAPER_SESSIONS, PAPER_FRAMES = 175, 500


def _warm(client, n_workers: int) -> None:
    """Wait for the workers and import the flow module (Prefect, dynopets) in each of them."""
    client.wait_for_workers(n_workers, timeout=300)

    def _imp() -> str:
        import flows.release  # noqa: F401

        return os.getpid()

    client.run(_imp)


def _run(sessions: list[Path], root: Path, P: dict, w: int) -> tuple[float, dict, float]:
    import logging

    import yaml
    from distributed import Client, LocalCluster
    from prefect_dask import DaskTaskRunner

    from flows.release import release

    cache = root / f"cache-w{w}"
    shutil.rmtree(cache, ignore_errors=True)
    shutil.rmtree(root / f"out-w{w}", ignore_errors=True)
    # a fresh stage store (flow.cache_dir) and Prefect result folder per run: no cache hits
    P = {**P, "flow": {**P["flow"], "cache_dir": str(cache), "artifacts_dir": str(root / f"out-w{w}" / "artifacts")}}
    pf = root / f"params-w{w}.yaml"
    pf.write_text(yaml.safe_dump(P))
    os.environ["DYNOPETS_CACHE_DIR"] = str(cache)
    for name in ("distributed", "prefect_dask"):  # the scheduler runs in this process
        logging.getLogger(name).setLevel(logging.WARNING)
    with LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.WARNING) as cluster, Client(cluster) as client:
        _warm(client, w)
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        r = release.with_options(task_runner=DaskTaskRunner(address=cluster.scheduler_address))(
            sessions=sessions, out=root / f"out-w{w}", params_file=pf, export=False)
        wall = time.perf_counter() - t0
    return wall, r, load


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sessions", type=int, default=8, help="number of simulated sessions (default 8)")
    ap.add_argument("--frames", type=int, default=80, help="frames per session (default 80)")
    ap.add_argument("--width", type=int, default=320, help="image width (default 320)")
    ap.add_argument("--height", type=int, default=240, help="image height (default 240)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="Dask worker counts to time (default 1 2)")
    ap.add_argument("--root", type=Path, default=None,
                    help="work folder; simulated sessions are kept there and reused by later runs (default: a temp dir)")
    ap.add_argument("--video", action="store_true", help="also write each session's diagnostics video (flow.write_video)")
    a = ap.parse_args()
    root = (a.root or Path(tempfile.mkdtemp(prefix="bench_release_"))).resolve()
    os.environ["DYNOPETS_CACHE_DIR"] = str(root / "cache-parent")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per worker: the speed-up is then the worker count's

    import yaml

    from dynopets.config import load_params
    from dynopets.sim.simulate import simulate_session

    sp = load_params().sim.model_copy(update={"width": a.width, "height": a.height})
    t0 = time.perf_counter()
    sessions = []
    for k in range(a.sessions):
        d = root / "sessions" / f"s{k:02d}_{a.frames}_{a.width}"
        if not (d / "session.yaml").exists():
            simulate_session(d, sp, frames=a.frames, seed=10 + k, object_name=OBJECTS[k % len(OBJECTS)])
        sessions.append(d)
    print(f"sessions: {a.sessions} x {a.frames} frames at {a.width}x{a.height} (video {'on' if a.video else 'off'}) ready in {time.perf_counter() - t0:.0f} s "
          f"({root / 'sessions'})")
    P = yaml.safe_load((ROOT / "params.yaml").read_text())
    P["flow"]["write_video"] = bool(a.video)  # the overlay video is a diagnostic, not part of the release
    P["relative"]["workers"] = 1  # sessions are the parallel unit: no nested edge worker processes
    P["fusion"]["anchors"]["workers"] = 1  # ... nor depth-anchor worker processes
    P["flow"]["task_threads"] = 1  # one core per session: 1 Dask worker really uses one core

    from flows.release import prefect_api

    res = {}
    with prefect_api() as url:
        print(f"Prefect API shared by the run and every session: {url}")
        for w in a.workers:
            wall, r, load = _run(sessions, root, P, w)
            res[w] = (wall, r)
            ss = list(r["sessions"].values())
            if not ss:
                print(f"dask {w} worker(s): every session failed: {r['failed']}")
                continue
            rss = [s["peak_rss_mb"] for s in ss]
            ps = [s["wall_s"] for s in ss]
            ov = [s["overhead_s"] for s in ss if s["overhead_s"] is not None]
            print(f"dask {w} worker(s): wall {wall:.1f} s (load avg before {load:.1f}); {len(ss)} ok, {len(r['failed'])} failed; "
                  f"per session wall {min(ps):.1f}-{max(ps):.1f} s (mean {sum(ps) / len(ps):.1f}); "
                  f"fixed overhead per session mean {sum(ov) / max(len(ov), 1):.1f} s (max {max(ov, default=0):.1f}); "
                  f"peak RSS per session mean {sum(rss) / len(rss):.0f} MB, max {max(rss):.0f} MB")
            for name, why in r["failed"].items():
                print(f"  failed {name}: {why.splitlines()[0]}")
    ok = {w: v for w, v in res.items() if v[1]["sessions"]}
    if 1 in ok and 2 in ok:
        print(f"speed-up 2 vs 1 workers: {ok[1][0] / ok[2][0]:.2f}x (target >= 1.7x)")
    if not ok:
        return
    w = max(ok)
    wall, r = ok[w]
    ss = list(r["sessions"].values())
    frames = sum(s["n_frames"] or a.frames for s in ss)
    fps = frames / wall
    c = sum(s["flow_s"] for s in ss if s["flow_s"] is not None) / max(frames, 1)  # flow s per frame, per session process
    o = sum(s["overhead_s"] for s in ss if s["overhead_s"] is not None) / len(ss)
    E = sum(s["wall_s"] for s in ss) / wall  # sessions running at once, on average (parallel efficiency x workers)
    T = PAPER_SESSIONS * (o + PAPER_FRAMES * c) / E
    scale = (640 * 480) / (a.width * a.height)
    print(f"throughput with {w} worker(s): {fps:.2f} frames/s at {a.width}x{a.height} ({frames} frames in {wall:.1f} s)")
    print(f"per-frame cost c = sum(flow_s) / frames = {c:.3f} s; overhead o = {o:.1f} s/session; "
          f"concurrency E = sum(session wall) / run wall = {E:.2f}")
    print(f"estimate, 175 sessions x 500 frames, {w} worker(s) on this machine: T = 175 (o + 500 c) / E = "
          f"{T / 3600:.1f} h at {a.width}x{a.height} (assumes cost linear in frames); at 640x480 at most "
          f"x{scale:.0f} if every stage scaled with pixels: {T * scale / 3600:.1f} h (upper bound); "
          f"on M such machines of a Dask cluster: T / M")


if __name__ == "__main__":
    main()
