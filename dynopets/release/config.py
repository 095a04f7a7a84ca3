"""``params.yaml`` section ``release``: dataset export (BOP, DynOPETs HDF5, TUM), splits, manifest."""

from typing import Literal

from pydantic import Field, model_validator

from dynopets.config.base import Section


class ReleaseParams(Section):
    """Parameters of the release export (see ``docs/release.md``)."""

    # ------------------------------------------------------------------ BOP
    bop_split: str = Field("test", description="BOP split folder the scenes are written to (bop/<split>/<scene_id>)")
    bop_depth_scale_mm: float = Field(
        0.1, gt=0, description="BOP depth PNG unit in mm (scene_camera depth_scale); 0.1 mm keeps sub-mm registration"
    )
    visib_method: Literal["hysteresis", "bop"] = Field(
        "hysteresis", description="bop: calc_gt_info's test; hysteresis: BOP's test grown over near-surface occluders and holes"
    )
    visib_delta_mm: float = Field(15.0, gt=0, description="BOP visibility tolerance delta (mm): strong occlusion evidence")
    visib_delta_low_mm: float = Field(
        5.0, gt=0, description="hysteresis: pixels this far in front of the model, connected to strong ones, are hidden"
    )
    visib_hole_radius_px: float = Field(
        6.0, ge=0, description="hysteresis: a pixel without depth takes the state of the nearest measured one within this"
    )
    visib_self_radius_px: int = Field(
        1, ge=0, le=5, description="hysteresis: occlusion is measured against the nearest model surface within this radius "
        "(registration footprint at the object's own depth edges is not an occluder)"
    )
    visib_occluder_min_px: int = Field(
        8, ge=0, description="hysteresis: a connected weak region of at least this many pixels is an occluder without "
        "a strong pixel (0: off)"
    )
    visib_hole_ray_test: bool = Field(
        True, description="hysteresis: decide holes of the registered depth along the raw depth camera's ray when possible"
    )
    visib_bleed_filter: Literal["off", "edge", "opening"] = Field(
        "off", description="hysteresis: bleed filter of the registration the test reads (depth/ keeps calib's 'edge'); "
        "off keeps the z-buffered samples of the band beside every occluder edge"
    )
    visib_mode: Literal["bop19", "bop18"] = Field(
        "bop19", description="bop19: pixels without depth (beyond the hole radius) count as visible; bop18: as not visible"
    )
    render_canvas_factor: int = Field(
        3, ge=1, description="silhouette canvas = factor x image (BOP: 3) so px_count_all includes truncated parts"
    )
    rgb_copy: bool = Field(True, description="copy RGB files byte for byte (no re-encoding); False: re-encode as PNG")
    io_threads: int = Field(2, ge=0, le=16, description="threads encoding PNGs while the next frame is computed (0: inline)")
    png_compression: int = Field(1, ge=0, le=9, description="PNG compression level of depth and mask files")
    # --------------------------------------------------------------- inputs
    pose_time_tol_s: float = Field(
        1e-3, gt=0, description="a TUM pose belongs to the frame whose device timestamp is within this tolerance"
    )
    mocap_max_gap_s: float = Field(
        0.05, gt=0, description="no camera pose for frames inside a Mocap dropout longer than this (s)"
    )
    model_diameter_rtol: float = Field(
        0.05, gt=0, description="models_info diameter must match the mesh within this relative tolerance (unit check)"
    )
    # ----------------------------------------------------------- TUM, split
    tum_digits: int = Field(17, ge=6, le=20, description="decimals written in exported TUM files (17: exact round trip)")
    cope_categories: list[str] = Field(
        default_factory=lambda: ["bottle", "bowl", "camera", "can", "laptop", "mug"],
        description="categories of the COPE subset; other sequences are listed in splits/UOPE_list.txt",
    )
    split_test_ratio: float = Field(0.3, ge=0, le=1, description="fraction of objects per category in the COPE test split")
    split_seed: int = Field(0, description="seed of the object shuffle of the COPE split")

    @model_validator(mode="after")
    def _deltas(self) -> "ReleaseParams":
        if self.visib_delta_low_mm > self.visib_delta_mm:
            raise ValueError("release.visib_delta_low_mm must not exceed release.visib_delta_mm")
        return self
