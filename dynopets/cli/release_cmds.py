"""Release commands: ``dynopets release export | verify | show``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from dynopets.cli.common import PARAMS_OPTION, console, get_params, user_errors

release_app = typer.Typer(
    name="release",
    help="Dataset releases: BOP / DynOPETs-HDF5 / TUM exports with a verifiable manifest.",
    no_args_is_help=True,
)


@release_app.command("export")
@user_errors
def export_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="release folder to write (replaced atomically if it exists)"),
    session: Optional[Path] = typer.Option(None, "--session", "-s", help="session folder (single-sequence export)"),
    poses: Optional[Path] = typer.Option(None, "--poses", "-p", help="TUM file of T_o2c on the device clock (e.g. fused.tum)"),
    model: Optional[Path] = typer.Option(
        None, "--model", "-m", help="canonical mesh (metres, frame o) or its folder with models_info.json"
    ),
    spec: Optional[Path] = typer.Option(None, "--spec", help="YAML listing several sequences (instead of --session)"),
    formats: str = typer.Option("bop,h5,tum", "--format", "-f", help="comma-separated subset of bop,h5,tum"),
    camera_poses: Optional[Path] = typer.Option(
        None, "--camera-poses", help="TUM file of T_c2m (camera in Mocap world), device clock"
    ),
    calib: Optional[Path] = typer.Option(
        None, "--calib", help="calibration YAML/JSON (T_c2cb, clock_offset_s, clock_drift); camera poses from Mocap"
    ),
    obj_id: Optional[int] = typer.Option(None, "--obj-id", help="BOP object id (default: object.id of session.yaml)"),
    scene_id: Optional[int] = typer.Option(None, "--scene-id", help="BOP scene id (default: 1)"),
    name: Optional[str] = typer.Option(None, "--name", help="sequence name (default: the session's name)"),
    metrics: Optional[Path] = typer.Option(None, "--metrics", help="JSON object of per-sequence metrics for the manifest"),
    params: Optional[Path] = PARAMS_OPTION,
) -> None:
    """Export annotated sequences as BOP scenes, DynOPETs-style HDF5 and TUM files, with a manifest.

    Exit 0 when the release is complete, 1 when a sequence failed (the release
    is written and marked incomplete in manifest.json).
    """
    from dynopets.release.export import export_release, parse_formats
    from dynopets.release.inputs import ReleaseSpec, load_spec, read_metrics, sequence_from_files

    p = get_params(params)
    fmts = parse_formats(formats)
    if spec is not None:
        if session is not None:
            raise typer.BadParameter("give either --spec or --session, not both")
        rs = load_spec(spec, p.release)
    else:
        if session is None or poses is None or model is None:
            raise typer.BadParameter("--session, --poses and --model are required without --spec")
        seq = sequence_from_files(session, poses, model, p.release, camera_poses, calib, obj_id, scene_id, name)
        rs = ReleaseSpec([seq], {seq.seq_name: read_metrics(metrics)} if metrics else {})
    man = export_release(rs.sequences, out, p.release, fmts, all_params=p, metrics=rs.metrics, failed=rs.failed,
                         progress=True)
    n_files = len(man["files"])
    for name_, s in man["sequences"].items():
        console.print(f"  {name_}: {s['n_annotated']}/{s['n_frames']} frames annotated, scene {s['scene_id']}")
    if man["status"] != "complete":
        for f in man["failed"]:
            console.print(f"[bold red]failed:[/] {f['sequence']}: {f['reason']}", highlight=False)
        console.print(f"[yellow]release INCOMPLETE[/]: {out} ({n_files} files, {len(man['failed'])} failed)")
        raise typer.Exit(1)
    console.print(f"[green]release complete[/]: {out} ({n_files} files)")


@release_app.command("verify")
@user_errors
def verify_cmd(
    release: Path = typer.Argument(..., help="release folder containing manifest.json"),
    allow_incomplete: bool = typer.Option(
        False, "--allow-incomplete", help="exit 0 for an intact release even if it is marked incomplete"
    ),
) -> None:
    """Re-hash every file against manifest.json; name each changed, missing or extra file.

    Exit 0 if intact and complete, 1 otherwise.
    """
    from dynopets.release.manifest import verify_release

    rep = verify_release(release)
    for kind, paths in (("changed", rep.changed), ("missing", rep.missing), ("extra", rep.extra)):
        for path in paths:
            console.print(f"[bold red]{kind}:[/] {path}", highlight=False)
    bad = not rep.intact
    if rep.status != "complete":
        for f in rep.failed:
            console.print(f"[yellow]incomplete:[/] {f['sequence']}: {f['reason']}", highlight=False)
        bad = bad or not allow_incomplete
    if bad:
        console.print(f"verify FAILED: {len(rep.changed)} changed, {len(rep.missing)} missing, {len(rep.extra)} extra, "
                      f"status {rep.status}")
        raise typer.Exit(1)
    console.print(f"[green]ok[/]: {rep.n_files} files match manifest.json (status {rep.status})")


@release_app.command("show")
@user_errors
def show_cmd(
    release: Path = typer.Argument(..., help="release folder containing manifest.json"),
    as_json: bool = typer.Option(False, "--json", help="print the manifest without the file list as JSON"),
) -> None:
    """Summarise a release: status, sequences, parameters digest, code version."""
    from rich.table import Table

    from dynopets.release.manifest import read_manifest

    man = read_manifest(release)
    if as_json:
        typer.echo(json.dumps({k: v for k, v in man.items() if k != "files"}, indent=1, sort_keys=True))
        return
    code = man["code"]
    console.print(f"status: {man['status']}; {len(man['files'])} files; params {man['params']['digest'][:12]}; "
                  f"dynopets {code['version']} @ {code.get('git_commit') or 'no git'}", highlight=False)
    tab = Table("sequence", "category", "obj_id", "scene_id", "annotated", "frames", "visib_fract_mean")
    for n, s in man["sequences"].items():
        v = s.get("visib_fract_mean")
        tab.add_row(n, s["category"], str(s["obj_id"]), str(s["scene_id"]), str(s["n_annotated"]), str(s["n_frames"]),
                    "-" if v is None else f"{v:.3f}")
    console.print(tab)
    for f in man["failed"]:
        console.print(f"[bold red]failed:[/] {f['sequence']}: {f['reason']}", highlight=False)


def _expand_sessions(paths: List[Path]) -> List[Path]:
    """A session folder as is; a folder of sessions -> its capture sessions (calibration/scan skipped)."""
    from dynopets.session import load_meta

    out: List[Path] = []
    for p in paths:
        if (p / "session.yaml").exists():
            out.append(p)
            continue
        subs = sorted(d for d in p.iterdir() if (d / "session.yaml").exists()) if p.is_dir() else []
        if not subs:
            raise ValueError(f"{p}: neither a session (no session.yaml) nor a folder of sessions")
        out += [d for d in subs if str(getattr(load_meta(d).kind, "value", load_meta(d).kind)) == "capture"]
    return out


@release_app.command("run")
@user_errors
def run_cmd(
    sessions: List[Path] = typer.Option(..., "--sessions", help="capture session folder, or a folder of sessions (repeatable)"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder: annotations/<name>/ per session and release/"),
    runner: str = typer.Option("threads", "--runner", help="task runner: threads | processes | dask"),
    workers: int = typer.Option(2, "--workers", "-j", help="parallel sessions (threads/processes) or Dask LocalCluster workers"),
    dask_address: Optional[str] = typer.Option(None, "--dask-address", help="existing Dask scheduler, e.g. tcp://host:8786 (implies --runner dask)"),
    calibration: Optional[Path] = typer.Option(None, "--calibration", help="hand-eye result (`dynopets calibrate session`)"),
    mem_limit_mb: float = typer.Option(0.0, "--mem-limit-mb", help="kill and fail a session whose processes exceed this RSS (0: no cap)"),
    no_export: bool = typer.Option(False, "--no-export", help="annotate only, do not export the release"),
    params: Optional[Path] = PARAMS_OPTION,
) -> None:
    """Annotate many sessions in parallel (Prefect `release` flow) and export one release.

    A failed session is retried once, reported, and does not stop the others; the release is
    then written and marked incomplete (exit 1).
    """
    import os

    p = get_params(params)
    os.environ.setdefault("DYNOPETS_CACHE_DIR", str(Path(p.flow.cache_dir).resolve()))
    from flows.release import make_task_runner, prefect_api, release

    if dask_address:
        runner = "dask"
        if not os.environ.get("PREFECT_API_URL"):
            console.print("[yellow]warning:[/] --dask-address without PREFECT_API_URL: the run's Prefect API listens on "
                          "127.0.0.1 only, so workers on other machines cannot report; start `prefect server start "
                          "--host 0.0.0.0` and export PREFECT_API_URL=http://HOST:4200/api on every machine (docs/release.md)")
    sessions = _expand_sessions(sessions)
    with prefect_api():  # one API for the flow, the Dask workers and every session process
        tr = make_task_runner(runner, workers, dask_address)
        res = release.with_options(task_runner=tr)(sessions=list(sessions), out=out, params_file=params,
                                                    calibration=calibration, mem_limit_mb=mem_limit_mb,
                                                    export=not no_export)
    for name, r in res["sessions"].items():
        over = "" if r.get("overhead_s") is None else f" ({r['overhead_s']:.1f} s process overhead)"
        console.print(f"  {name}: ok in {r['wall_s']:.1f} s{over}, peak RSS {r['peak_rss_mb']:.0f} MB", highlight=False)
    for name, why in res["failed"].items():
        console.print(f"[bold red]failed:[/] {name}: {why}", highlight=False)
    if res["status"] != "complete":
        console.print(f"[yellow]release INCOMPLETE[/]: {res['release']} ({len(res['failed'])} failed)")
        raise typer.Exit(1)
    console.print(f"[green]release complete[/]: {res['release']}")


def register(app: typer.Typer) -> None:
    """Add ``dynopets release ...`` to ``app``."""
    app.add_typer(release_app, name="release")
