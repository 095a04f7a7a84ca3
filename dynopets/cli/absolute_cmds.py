"""Absolute-pose commands: ``dynopets absolute import | estimate | smooth``."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from dynopets.cli.common import PARAMS_OPTION, console, get_params, user_errors


class ImportFormat(str, Enum):
    """Formats of external absolute estimates."""

    foundationpose = "foundationpose"
    tum = "tum"
    bop = "bop"


def register(app: typer.Typer) -> None:
    """Add the ``absolute`` command group to ``app``."""
    grp = typer.Typer(help="Absolute object poses T_o2c: import, estimate, smooth.", no_args_is_help=True)
    app.add_typer(grp, name="absolute")

    @grp.command("import")
    @user_errors
    def import_(
        session: Path = typer.Argument(..., help="session folder (its frames.csv gives frame numbers and times)"),
        format: ImportFormat = typer.Option(..., "--format", "-f", help="foundationpose | tum | bop"),
        out: Path = typer.Option(..., "--out", "-o", help="estimates file to write (.npz; .txt/.tum writes TUM)"),
        src: Optional[Path] = typer.Option(
            None, "--src", help="input: ob_in_cam folder, TUM file or BOP CSV "
            "(default for foundationpose: the session's estimates.foundationpose folder)"),
        obj_id: Optional[int] = typer.Option(None, "--obj-id", help="BOP: object id (default: session object.id)"),
        scene_id: Optional[int] = typer.Option(None, "--scene-id", help="BOP: only rows of this scene"),
        params: Optional[Path] = PARAMS_OPTION,
    ) -> None:
        """Import external per-frame T_o2c estimates into the dynopets estimate format."""
        from dynopets.absolute.errors import AbsoluteError
        from dynopets.absolute.importers import import_bop, import_foundationpose, import_tum
        from dynopets.session import Session

        p = get_params(params).absolute.imports
        s = Session(session)
        if src is None:
            if format is not ImportFormat.foundationpose or s.meta.estimates.foundationpose is None:
                raise AbsoluteError(f"{session}: give --src (the session lists no {format.value} estimates)")
            src = s.root / s.meta.estimates.foundationpose
        if format is ImportFormat.foundationpose:
            est, warn = import_foundationpose(src, s.frame_ids, s.timestamps, p)
        elif format is ImportFormat.tum:
            est, warn = import_tum(src, s.frame_ids, s.timestamps, p)
        else:
            oid = obj_id if obj_id is not None else (s.meta.object.id if s.meta.object else None)
            if oid is None:
                raise AbsoluteError(f"{session}: the session has no object; give --obj-id")
            est, warn = import_bop(src, s.frame_ids, s.timestamps, oid, p, scene_id)
        for w in warn:
            console.print(f"[yellow]warning:[/] {w}", highlight=False)
        est.save(out)
        console.print(f"{int(est.valid.sum())} of {est.n} frames have an estimate -> {out}")

    @grp.command("estimate")
    @user_errors
    def estimate(
        session: Path = typer.Argument(..., help="session folder with depth and masks"),
        model: Path = typer.Option(..., "--model", "-m", help="canonical object mesh (frame o, metres; OBJ/PLY)"),
        out: Path = typer.Option(..., "--out", "-o", help="estimates file to write (.npz)"),
        start: int = typer.Option(0, "--start", help="first row of frames.csv"),
        stop: Optional[int] = typer.Option(None, "--stop", help="row after the last one (default: all)"),
        params: Optional[Path] = PARAMS_OPTION,
    ) -> None:
        """Estimate T_o2c per frame with the built-in CPU model-based estimator (masked depth vs the CAD model)."""
        from dynopets.absolute.estimator import estimate_session

        p = get_params(params).absolute.estimator
        est = estimate_session(session, model, p, start=start, stop=stop, progress=True)
        est.save(out)
        console.print(f"{int(est.valid.sum())} of {est.n} frames have an estimate -> {out}")

    @grp.command("smooth")
    @user_errors
    def smooth(
        estimates: Path = typer.Argument(..., help="estimates .npz (from `absolute import` or `absolute estimate`)"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder (replaced atomically)"),
        symmetry: Optional[Path] = typer.Option(None, "--symmetry", help="BOP models_info.json with the object's symmetries"),
        obj_id: Optional[int] = typer.Option(None, "--obj-id", help="object id in --symmetry"),
        rrd: Optional[Path] = typer.Option(None, "--rrd", help="also write a rerun recording of the innovations"),
        plot: bool = typer.Option(True, "--plot/--no-plot", help="write innovations.png"),
        session: Optional[Path] = typer.Option(None, "--session", help="session folder: with --model, veto estimates whose posed model contradicts its depth and masks"),
        model: Optional[Path] = typer.Option(None, "--model", help="canonical mesh in the estimates' object frame (for the depth check)"),
        params: Optional[Path] = PARAMS_OPTION,
    ) -> None:
        """Smooth estimates with the outlier-gated, symmetry-aware SE(3) EKF + RTS smoother."""
        from dynopets.absolute.errors import AbsoluteError
        from dynopets.absolute.estimates import AbsoluteEstimates
        from dynopets.absolute.depthcheck import smooth_with_depth_check
        from dynopets.absolute.outputs import summary, write_result
        from dynopets.absolute.symmetry import SymmetryGroup
        from dynopets.session import Session

        P = get_params(params).absolute
        sym = None
        if symmetry is not None:
            if obj_id is None:
                raise AbsoluteError("--symmetry needs --obj-id (the object's key in models_info.json)")
            sym = SymmetryGroup.from_models_info(symmetry, obj_id)
        if (session is None) != (model is None):
            raise AbsoluteError("the depth check needs both --session and --model")
        res, check = smooth_with_depth_check(AbsoluteEstimates.load(estimates), P, sym,
                                             None if session is None else Session(session), model, progress=True)
        if check is not None and check.note:
            console.print(f"[yellow]note:[/] {check.note}", highlight=False)
        write_result(res, out, plot=plot, depth_check=check)
        if rrd is not None:
            from dynopets.viz.absolute import log_smoothing

            log_smoothing(res, rrd)
            console.print(f"rerun recording: {rrd}")
        s = summary(res)
        console.print(
            f"{s['accepted']} accepted, {s['rejected_outlier']} rejected as outliers, {s['symmetry_remapped']} "
            f"symmetry-remapped, {s['no_measurement']} without measurement, {s['depth_vetoed']} vetoed by the depth check -> {out}"
        )
