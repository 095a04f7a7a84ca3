"""``params.yaml`` section ``flow``: how the per-session flow runs."""

from typing import Literal

from pydantic import Field

from dynopets.config.base import Section


class FlowParams(Section):
    """Orchestration options of ``annotate_session`` (no algorithm parameters here)."""

    cache_dir: str = Field(".dynopets-cache", description="stage store and Prefect state (relative to the working directory)")
    artifacts_dir: str = Field("artifacts", description="per-session outputs go to <artifacts_dir>/<session name>/")
    absolute_source: Literal["auto", "foundationpose", "builtin"] = Field(
        "auto", description="auto: imported FoundationPose output if the session has it, else the built-in estimator"
    )
    tracks_source: Literal["auto", "cotracker", "builtin"] = Field(
        "auto", description="auto: imported CoTracker tracks if the session has them, else the built-in tracker"
    )
    task_threads: int = Field(2, ge=1, description="threads of the per-session task runner (1 when sessions are the parallel unit)")
    write_rrd: bool = Field(True, description="write the rerun recording session.rrd")
    write_video: bool = Field(True, description="write the box overlay overlay.mp4")
    video_preset: Literal["ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow"] = Field(
        "ultrafast", description="x264 preset of overlay.mp4 (slower = smaller file, same quality setting)")
    video_crf: int = Field(20, ge=0, le=51, description="x264 constant rate factor of overlay.mp4 (lower = better, larger; 23 = x264's default)")
