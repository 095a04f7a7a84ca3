"""``params.yaml`` section ``view``: rerun logging options."""

from pydantic import Field

from dynopets.config.base import Section


class ViewParams(Section):
    """Rerun diagnostics options."""

    every_nth_frame: int = Field(1, ge=1, description="log every n-th frame's images")
    jpeg_quality: int = Field(85, ge=10, le=100, description="RGB images that are not JPEG files are logged JPEG-compressed at this quality")
