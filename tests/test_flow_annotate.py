"""The per-session Prefect flow end to end on a small simulated session.

Covers: artifacts and report, content-based caching (changing one fusion
parameter recomputes only fusion and what follows), and SIGKILL mid-run
followed by a re-run giving byte-identical artifacts.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from dynopets.config import load_params

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sim_session(tmp_path_factory) -> Path:
    from dynopets.sim.simulate import simulate_session

    root = tmp_path_factory.mktemp("flow")
    sim = load_params().sim.model_copy(update={"width": 320, "height": 240})
    return simulate_session(root / "sess", sim, frames=36, seed=4, object_name="mug")


def _params_file(folder: Path, cache: Path, frame_cache: bool = True, **fusion_graph) -> Path:
    doc = yaml.safe_load((ROOT / "params.yaml").read_text())
    doc["check"]["frame_cache"] = frame_cache
    doc["flow"]["cache_dir"] = str(cache)
    doc["flow"]["artifacts_dir"] = str(folder / "artifacts")
    doc["fusion"]["graph"].update(fusion_graph)
    p = folder / f"params_{len(list(folder.glob('params_*.yaml')))}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def _digests(folder: Path) -> dict[str, str]:
    out = {}
    for f in sorted(folder.rglob("*")):
        if f.is_file() and f.suffix != ".rrd":
            data = f.read_bytes()
            if f.name == "report.json":
                doc = json.loads(data)
                doc.pop("timing")
                data = json.dumps(doc, sort_keys=True).encode()
            out[str(f.relative_to(folder))] = hashlib.sha256(data).hexdigest()
    return out


def _stage_dirs(cache: Path) -> dict[str, set[str]]:
    store = cache / "store"
    return {d.name: {k.name for k in d.iterdir() if (k / ".complete").exists()} for d in store.iterdir() if d.is_dir()}


def test_flow_artifacts_and_cache(sim_session, tmp_path):
    from flows.annotate import _prebuild, annotate_session

    cache = tmp_path / "cache"
    p1 = _params_file(tmp_path, cache)
    # the CLI pre-builds the check and the imports while the server boots: the flow must take those very folders
    _prebuild(sim_session.resolve(), load_params(p1)).join()
    pre = _stage_dirs(cache)
    assert set(pre) == {"check", "tracks", "absolute"} and all(len(v) == 1 for v in pre.values()), pre
    stamps = {k: (cache / "store" / k / next(iter(v)) / ".timing.json").read_text() for k, v in pre.items()}
    from flows.annotate import STAGE_DONE

    done: list = []
    STAGE_DONE.append(lambda name, folder: done.append((name, Path(folder))))
    try:
        dest = annotate_session(session=sim_session, params_file=p1)
    finally:
        STAGE_DONE.pop()
    # the CLI's progress lines: each stage once, with its folder
    assert sorted(n for n, _ in done) == sorted(["check", "cad", "tracks", "absolute", "edges", "smooth", "fuse", "diagnostics"]), done
    assert all((f / ".complete").exists() for _, f in done)
    for k, v in pre.items():
        assert _stage_dirs(cache)[k] == v
        assert (cache / "store" / k / next(iter(v)) / ".timing.json").read_text() == stamps[k], f"the flow rebuilt {k}"
    names = {f.name for f in Path(dest).rglob("*")}
    for want in ("report.json", "edge_weights.csv", "raw_T_o2c.tum", "refined_T_o2c.tum", "rel_T_o2c.tum",
                 "fused_T_o2c.tum", "session.rrd", "overlay.mp4", "smoother_innovations.png", "cad_before_after.png"):
        assert want in names, want
    assert not [n for n in names if "partial" in n or n.endswith(".tmp")]
    rep = json.loads((Path(dest) / "report.json").read_text())
    assert set(rep["accuracy"]) == {"raw", "refined", "rel", "fused"}
    assert rep["accuracy"]["fused"]["n"] == rep["n_frames"]
    # the rerun recording: images of every frame, each source's pose wherever it has one (columns)
    from dynopets.viz.rr import rrd_summary

    rows = rrd_summary(Path(dest) / "session.rrd")
    n = rep["n_frames"]
    assert rows["/camera/rgb/image"] == rows["/depth"] == rows["/camera/rgb/mask"] == n
    assert rows["/camera/rgb/boxes/fused"] == rows["/camera/rgb/boxes/raw"] == rows["/camera/rgb/axes/fused"] == n + 1
    assert 0 < rows["/camera/objects/gt"] <= n
    for src in ("raw", "refined", "rel", "fused"):  # a TUM row per frame with a pose
        tum = (Path(dest) / "trajectories" / f"{src}_T_o2c.tum").read_text().splitlines()
        assert rows[f"/camera/objects/{src}"] == len([ln for ln in tum if ln and not ln.startswith("#")]), src
    assert rows.get("/flags", 0) == rows.get("/series/flagged", 0)
    assert rows["/series/prior_residual_mm"] > 0
    _rerun_verifies(Path(dest) / "session.rrd")
    before = _stage_dirs(cache)
    # change one fusion parameter: only fuse and diagnostics are recomputed
    p2 = _params_file(tmp_path, cache, reliable_information=2e5)
    annotate_session(session=sim_session, params_file=p2)
    after = _stage_dirs(cache)
    new = {k for k in after if after[k] - before.get(k, set())}
    assert new == {"fuse", "diagnostics"}, new
    # and the unchanged parameters again: nothing new at all
    annotate_session(session=sim_session, params_file=p1)
    assert _stage_dirs(cache) == after


def _rerun_verifies(rrd: Path) -> None:
    """``rerun rrd verify`` (the SDK's own CLI) loads the file, its chunks and its manifest without error."""
    exe = Path(sys.executable).parent / "rerun"
    if not exe.exists():
        pytest.skip("no rerun CLI next to this interpreter")
    r = subprocess.run([str(exe), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "without error" in (r.stdout + r.stderr), r.stdout + r.stderr


def test_prebuild_of_a_defective_session_leaves_it_to_the_flow(sim_session, tmp_path):
    """A check that fails on the pre-build thread raises nothing there and leaves no folder."""
    import shutil

    from flows.annotate import _prebuild

    bad = tmp_path / "bad"
    shutil.copytree(sim_session, bad)
    next((bad / "depth").glob("*.png")).unlink()
    cache = tmp_path / "cache"
    th = _prebuild(bad, load_params(_params_file(tmp_path, cache)))
    th.join()
    assert not list((cache / "store").glob("check/*/.complete"))
    assert not list((cache / "store").glob("check/.*.partial"))
    assert _prebuild(tmp_path / "no-such-session", load_params(_params_file(tmp_path, cache))) is None


def test_frame_cache_changes_no_artifact(sim_session, tmp_path):
    """The stages read depth and masks from the check's frame cache or decode the PNGs: the same artifacts."""
    from flows.annotate import annotate_session

    on = annotate_session(session=sim_session, out=tmp_path / "on", params_file=_params_file(tmp_path, tmp_path / "c_on"))
    check = next((tmp_path / "c_on" / "store" / "check").iterdir())
    assert (check / "frames.json").exists(), "check.frame_cache: true must leave the cache in the check's folder"
    off = annotate_session(session=sim_session, out=tmp_path / "off",
                           params_file=_params_file(tmp_path, tmp_path / "c_off", frame_cache=False))
    assert not list((tmp_path / "c_off" / "store" / "check").glob("*/frames.json"))
    assert _digests(Path(on)) == _digests(Path(off))


def test_sigkill_then_rerun_is_byte_identical(sim_session, tmp_path):
    env = dict(os.environ)
    env.pop("DYNOPETS_CACHE_DIR", None)

    def run(cache: Path, out: Path, kill_after_stage: str | None = None) -> None:
        params = _params_file(tmp_path, cache)
        e = dict(env, DYNOPETS_CACHE_DIR=str(cache))
        cmd = [sys.executable, "-m", "dynopets", "annotate", str(sim_session), "--out", str(out), "--params", str(params)]
        proc = subprocess.Popen(cmd, env=e, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        if kill_after_stage is None:
            _, err = proc.communicate(timeout=900)
            assert proc.returncode == 0, err.decode()[-2000:]
            return
        deadline = time.time() + 900
        while time.time() < deadline and proc.poll() is None:
            if list((cache / "store" / kill_after_stage).glob("*/.complete")):
                os.killpg(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.2)
        proc.wait()
        assert not out.exists(), "a killed run must not leave an artifact folder"

    run(tmp_path / "c_ref", tmp_path / "ref")
    run(tmp_path / "c_kill", tmp_path / "killed", kill_after_stage="edges")
    run(tmp_path / "c_kill", tmp_path / "killed")
    # the re-run cleared whatever the killed run had half-built
    assert not list((tmp_path / "c_kill" / "store").rglob("*.partial"))
    assert _digests(tmp_path / "killed") == _digests(tmp_path / "ref")


def test_ctrl_c_stops_everything_and_says_how_to_resume(sim_session, tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) mid-run: exit 130 with one line that
    names the store and how to resume, no artifact folder, and no server or worker process left behind."""
    cache, out = tmp_path / "c_int", tmp_path / "interrupted"
    env = dict(os.environ, DYNOPETS_CACHE_DIR=str(cache))
    cmd = [sys.executable, "-m", "dynopets", "annotate", str(sim_session), "--out", str(out), "--params", str(_params_file(tmp_path, cache))]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.time() + 900
    while time.time() < deadline and proc.poll() is None and not list((cache / "store" / "edges").glob("*/.complete")):
        time.sleep(0.1)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    text = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 130, text[-3000:]
    flat = " ".join(text.split())
    assert "interrupted:" in flat and str((cache / "store").resolve()) in flat and "resumes" in flat, text[-3000:]
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text[-3000:]  # neither the flow's nor a worker's
    assert "done check" in flat, text[-3000:]  # the progress lines of the stages done before the interrupt
    assert not out.exists(), "an interrupted run must not leave an artifact folder"
    for _ in range(50):  # the server and the workers were stopped before the process exited
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("processes of the interrupted run are still alive")
