"""Fusion commands: ``fuse`` (pose graph) and ``import-masks`` (SAM2 masks into a session)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from dynopets.cli.common import PARAMS_OPTION, console, get_params, user_errors


def register(app: typer.Typer) -> None:
    """Add the fusion commands to ``app``."""

    @app.command()
    @user_errors
    def fuse(
        abs_path: Path = typer.Option(..., "--abs", help="refined absolute T_o2c: .npz (T_o2c, frame_index, t, flags) or a TUM file"),
        edges: Optional[Path] = typer.Option(None, "--edges", help="relative edges npz (dynopets.relative.edges.RelativeEdges); omit for priors only"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder (fused TUM, per-frame CSV, covariances, fusion_report.json)"),
        flags: Optional[Path] = typer.Option(None, "--flags", help="smoother flags: CSV (index,flag[,t]) or JSON; overrides flags in the npz"),
        overrides: Optional[Path] = typer.Option(None, "--overrides", help="manual overrides YAML (default: SESSION/overrides.yaml when --session is given and it exists)"),
        session: Optional[Path] = typer.Option(None, "--session", help="session folder: intrinsics for the box criterion, frame table for TUM timestamps, mask flags"),
        model: Optional[Path] = typer.Option(None, "--model", help="canonical object mesh (frame o, metres): its tight box drives the box-jitter criterion"),
        box_size: Optional[tuple[float, float, float]] = typer.Option(None, "--box-size", help="object box sizes x y z in metres (centred at the origin), instead of --model"),
        mask_flags: bool = typer.Option(True, "--mask-flags/--no-mask-flags", help="down-weight frames flagged in SESSION/masks/flags.json"),
        symmetry: Optional[Path] = typer.Option(None, "--symmetry", help="BOP models_info.json with the object's symmetries (continuous: align the priors' angle to the edges)"),
        obj_id: Optional[int] = typer.Option(None, "--obj-id", help="the object's key in --symmetry (default: its only entry)"),
        params: Optional[Path] = PARAMS_OPTION,
    ) -> None:
        """Fuse absolute and relative poses in a pose graph with automatic reliability."""
        from dynopets.fusion.run import fuse_files

        p = get_params(params)
        res, _ = fuse_files(abs_path, out, p.fusion, edges_path=edges, flags_path=flags, session=session,
                            overrides_path=overrides, model=model, box_size=box_size, use_mask_flags=mask_flags, progress=True,
                            symmetry=symmetry, obj_id=obj_id)
        n_dw = int(res.downweighted.sum())
        console.print(
            f"fused {len(res.frame_index)} frames in {len(res.rounds)} round(s), "
            f"{'converged' if res.converged else 'NOT converged'}; {n_dw} prior(s) not reliable; outputs in {out}"
        )
        for note in res.notes:
            console.print(f"[yellow]note:[/] {note}", highlight=False)

    @app.command("import-masks")
    @user_errors
    def import_masks_cmd(
        session: Path = typer.Argument(..., help="session folder"),
        src: Path = typer.Argument(..., help="folder of PNG masks (png, palette) or a COCO RLE JSON file (coco-rle)"),
        fmt: str = typer.Option(..., "--format", help="png (binary per frame) | palette (indexed PNG, several ids) | coco-rle (JSON)"),
        object_id: Optional[int] = typer.Option(None, "--object-id", help="object to import: palette index or COCO object/track/category id"),
        by: str = typer.Option("name", "--by", help="map masks to frames by the frame number in the name (name) or by sorted order (index)"),
        allow_missing: bool = typer.Option(False, "--allow-missing", help="write empty masks (flagged 'missing') for frames without one"),
        depth_check: bool = typer.Option(True, "--depth-check/--no-depth-check", help="flag masks whose boundary has no depth edge (reads all depth frames)"),
        params: Optional[Path] = PARAMS_OPTION,
    ) -> None:
        """Import external (SAM2) masks into SESSION/masks and flag suspect ones in masks/flags.json."""
        from dynopets.masks.importer import import_masks

        p = get_params(params)
        rep = import_masks(session, src, fmt, p.fusion.masks, object_id=object_id, by=by, allow_missing=allow_missing,
                           depth_check=depth_check, progress=True)
        counts = ", ".join(f"{k}: {v}" for k, v in sorted(rep.flag_counts.items())) or "none"
        console.print(f"{rep.n_frames} masks written to {rep.folder} (depth check {rep.depth_check}); "
                      f"{rep.n_flagged} flagged ({counts})")
