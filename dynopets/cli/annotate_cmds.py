"""``dynopets annotate``: run the per-session Prefect flow."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Optional

import typer

from dynopets.cli.common import PARAMS_OPTION, console, get_params, user_errors


def accuracy_lines(report: dict) -> list[str]:
    """The ATE/RPE table of a ``report.json`` as fixed-width text (paper's supplementary layout)."""
    acc = report.get("accuracy")
    if not acc:
        return ["no ground truth: accuracy not evaluated"]
    head = f"{'source':<8} {'ATE mm mean/med/max':>22} {'ATE deg mean/med/max':>22} {'RPE mm mean/max':>16} {'RPE deg mean/max':>17}"
    lines = [f"{report['session']}: accuracy vs {report.get('accuracy_vs', 'ground truth')} ({report['n_frames']} frames)", head]
    for name, r in acc.items():
        a, ad, rp, rd = r["ate_mm"], r["ate_deg"], r["rpe_mm"], r["rpe_deg"]
        lines.append(
            f"{name:<8} {a['mean']:7.2f}/{a['median']:6.2f}/{a['max']:7.2f} {ad['mean']:7.2f}/{ad['median']:6.2f}/{ad['max']:7.2f} "
            f"{rp['mean']:7.2f}/{rp['max']:8.2f} {rd['mean']:7.2f}/{rd['max']:8.2f}"
        )
    return lines


def print_accuracy(report: dict) -> None:
    """Print :func:`accuracy_lines` to stdout."""
    print("\n".join(accuracy_lines(report)))


def register(app: typer.Typer) -> None:
    """Add ``annotate`` to ``app``."""

    @app.command()
    @user_errors
    def annotate(
        session: Path = typer.Argument(..., help="capture session folder"),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="artifact folder (default <flow.artifacts_dir>/<session name>)"),
        calibration: Optional[Path] = typer.Option(None, "--calibration", help="hand-eye result of `dynopets calibrate session` (enables T_o2m)"),
        calibration_session: Optional[Path] = typer.Option(None, "--calibration-session", help="calibration session of the same rig; the flow computes the hand-eye (cached)"),
        params: Optional[Path] = PARAMS_OPTION,
    ) -> None:
        """Annotate a capture session: absolute + relative poses fused in a pose graph, with diagnostics."""
        t_start = time.time()
        p = get_params(params)
        os.environ.setdefault("DYNOPETS_CACHE_DIR", str(Path(p.flow.cache_dir).resolve()))
        from tasks import _server

        _server.start_early()  # the local Prefect API boots on the other core while the pipeline imports
        from flows.annotate import STAGE_DONE, run_annotate
        from tasks.cache import stage_built_since, stage_timing

        def progress(stage: str, folder: Path) -> None:  # one line per stage as it is done
            built = stage_built_since(folder, t_start)
            took = stage_timing(folder)
            what = f"{took:.1f} s" if built and took is not None else "cached"
            console.print(f"  [green]done[/] {stage:<12} {what}", highlight=False)

        STAGE_DONE.append(progress)
        try:
            dest = run_annotate(session=session, out=out, params_file=params, calibration=calibration,
                                calibration_session=calibration_session)
        except KeyboardInterrupt:  # typer then exits with 130
            console.print(f"[yellow]interrupted:[/] the stages still running finish first; they and the finished ones are kept in "
                          f"{Path(p.flow.cache_dir).resolve() / 'store'}, and the same command resumes from them (the artifact "
                          "folder is only ever written whole)", highlight=False)
            raise
        finally:
            STAGE_DONE.remove(progress)  # a second command in this process (tests, notebooks) prints its own lines only
        report = json.loads((Path(dest) / "report.json").read_text())
        print_accuracy(report)
        for stage, notes in report.get("notes", {}).items():
            for note in notes:
                console.print(f"[yellow]{stage}:[/] {note}", highlight=False)
        console.print(f"artifacts: {dest}  (total {report['timing']['total']['wall_s']:.1f} s)")
