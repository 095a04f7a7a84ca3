"""``params.yaml`` section ``check``: thresholds of ``dynopets check``."""

from pydantic import Field

from dynopets.config.base import Section


class CheckParams(Section):
    """Session validation thresholds."""

    mocap_max_gap_s: float = Field(0.1, gt=0, description="a Mocap gap longer than this is a dropout defect")
    frame_gap_factor: float = Field(3.0, gt=1, description="a frame interval above factor/fps is reported as a warning")
    min_mask_pixels: int = Field(1, ge=1, description="a mask with fewer object pixels is 'empty'")
    frame_cache: bool = Field(True, description="the annotate flow's check keeps the decoded depth and masks in its stage folder "
                              "(about 190 MB per 500 frames at 480x360 depth), so later stages do not decode the PNGs again")
