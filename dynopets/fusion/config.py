"""``params.yaml`` section ``fusion``: pose graph, LM, automatic reliability, mask flags."""

from typing import Literal

from pydantic import Field, field_validator

from dynopets.config.base import Section
from dynopets.masks.config import MaskParams


class GraphParams(Section):
    """Factor weights. Information values are the diagonal of a 6x6 matrix (1/rad^2 and 1/m^2)."""

    reliable_information: float = Field(1e5, gt=0, description="prior information of a reliable absolute pose (paper: 1e5)")
    unreliable_information: float = Field(1e3, gt=0, description="prior information of a mildly unreliable pose (paper: 1e2-1e3)")
    outlier_information: float = Field(1e2, gt=0, description="prior information of a grossly wrong pose (paper: 1e2)")
    flag_level: dict[str, Literal["reliable", "unreliable", "outlier", "none"]] = Field(
        default_factory=lambda: {
            "accepted": "reliable",
            "symmetry_remapped": "reliable",
            # the refined pose of a frame whose measurement the smoother rejected is the smoother's interpolation
            # (its own sigma ~0.5 deg / 2 mm on simulator sessions), not the rejected measurement
            "rejected_outlier": "unreliable",
            "no_measurement": "outlier",
        },
        description="initial weight level per smoother flag (none = no prior factor)",
    )

    @field_validator("flag_level")
    @classmethod
    def _all_flags(cls, v: dict[str, str]) -> dict[str, str]:
        want = {"accepted", "symmetry_remapped", "rejected_outlier", "no_measurement"}
        if set(v) != want:
            raise ValueError(f"flag_level needs exactly the keys {sorted(want)}, got {sorted(v)}")
        return v

    rejected_smoother_information: bool = Field(
        True, description="frames the smoother rejected (refined pose = its interpolation) get the isotropic information "
        "min(1/sigma_rot^2, 1/sigma_trans^2) of the smoother's own covariance there (largest eigenvalues), clipped to "
        "[unreliable_information, reliable_information], when the absolute input carries it (refined.npz cov_pose_gtsam)",
    )
    prior_frame: Literal["object", "camera"] = Field(
        "object",
        description="frame of the isotropic prior information: 'object' = rotation about the object origin and "
        "translation of the object origin; 'camera' = GTSAM's node tangent of X = T_c2o (a left perturbation of "
        "T_o2c in the camera frame, about the camera origin)",
    )
    prior_rotation_scale: float = Field(
        0.3, gt=0, description="the rotation block of every prior's information diagonal, relative to the translation "
        "block (1 = the paper's isotropic diagonal; 1e5 in both claims 0.18 deg and 3.2 mm, the simulator's refined poses "
        "err 0.3 deg and 1.3 mm per axis: docs/fusion.md)",
    )
    motion_edges: bool = Field(
        True, description="between-factors of the smoother's own frame-to-frame motion, with the information of its "
        "RTS cross-covariances (refined.npz cov_cross_gtsam), between consecutive frames whose priors are both reliable: "
        "the smoothed poses' errors are correlated in time, which independent priors cannot say",
    )
    motion_information_scale: float = Field(
        2.5, gt=0, description="scale of the motion edges' information (NEES of the increments against the simulator's truth: "
        "median 2.2-2.8 where chi2_6 has 5.35, i.e. the smoother's covariance overstates their noise 2-2.4x)",
    )
    symmetry_align: bool = Field(
        True, description="objects with a continuous symmetry: rotate each absolute prior about the symmetry axis into "
        "the relative edges' angle before fusing (the angle is unobservable to the absolute estimator; docs/fusion.md)",
    )
    symmetry_huber_deg: float = Field(2.0, gt=0, description="Huber width (deg) of the robust angle synchronisation over the edges")
    robust_kernel: Literal["none", "huber", "cauchy"] = Field("none", description="robust kernel on absolute priors")
    robust_k: float = Field(3.0, gt=0, description="kernel width in whitened units (sigmas)")
    relative_robust_kernel: Literal["none", "huber", "cauchy"] = Field("cauchy", description="robust kernel on relative edges")
    relative_robust_k: float = Field(5.0, gt=0, description="kernel width of the relative edges' kernel (whitened units of a 6-dof factor)")


class LMParams(Section):
    """Levenberg-Marquardt stopping criteria and damping (``gtsam.LevenbergMarquardtParams``)."""

    max_iterations: int = Field(100, ge=1)
    relative_error_tol: float = Field(1e-10, ge=0, description="stop when the relative decrease of the error is below this")
    absolute_error_tol: float = Field(1e-10, ge=0, description="stop when the absolute decrease of the error is below this")
    error_tol: float = Field(0.0, ge=0, description="stop when the total error is below this")
    lambda_initial: float = Field(1e-5, gt=0)
    lambda_factor: float = Field(10.0, gt=1)
    lambda_upper_bound: float = Field(1e5, gt=0)
    lambda_lower_bound: float = Field(0.0, ge=0)
    diagonal_damping: bool = Field(False, description="scale damping by the Hessian diagonal")


class ReliabilityParams(Section):
    """Automatic down-weighting of absolute edges (see docs/fusion.md, 'Automatic reliability').

    A frame is flagged by a criterion when its score exceeds ``max(floor, median + z * 1.4826 * MAD)``,
    the statistics being taken over the frames trusted at the first round and then frozen.
    """

    enabled: bool = True
    max_rounds: int = Field(6, ge=1, description="solve / measure / down-weight rounds before giving up on a fixed point")
    z_threshold: float = Field(4.0, gt=0, description="robust z-score above which a score is an outlier")
    severe_factor: float = Field(3.0, ge=1, description="score / threshold above which outlier_information is used")
    chain_window: int = Field(15, ge=1, description="chain: frames each side whose absolute poses predict frame i")
    chain_min_support: int = Field(4, ge=1, description="chain: fewer trusted predictors leave the frame undecided")
    chain_floor_mm: float = Field(6.0, ge=0)
    chain_floor_deg: float = Field(2.5, ge=0)
    chain_sigma_z: float = Field(
        3.0, ge=0, description="chain: a frame's threshold is sqrt(thr^2 + z^2 (sigma^2 - sigma_typ^2)), sigma = the deviation of its "
        "predictors' chains from the relative edges' information, sigma_typ its session median (0 = ignore the chain's precision)",
    )
    box_window: int = Field(4, ge=1, description="box: frames each side in the local polynomial fit of the box corners")
    box_degree: int = Field(2, ge=0, le=3, description="box: degree of the local fit in time")
    box_min_support: int = Field(5, ge=1)
    box_floor_px: float = Field(4.0, ge=0, description="box: mean corner deviation (px) always tolerated")
    box_irls_iterations: int = Field(3, ge=0, description="box: Tukey reweighting passes of the local fit")
    edge_check: bool = Field(True, description="reject relative edges that disagree with the absolute poses at both ends when both pass the box test")
    edge_floor_mm: float = Field(8.0, ge=0, description="edge screening: disagreement (mm) always tolerated")
    edge_floor_deg: float = Field(3.0, ge=0, description="edge screening: disagreement (deg) always tolerated")
    edge_frame_min_suspect: int = Field(
        3, ge=1, description="edge screening: a frame with at least this many suspect edges, being most of its edges, is blamed "
        "itself and its edges are kept",
    )
    edge_segment_min_edges: int = Field(
        3, ge=1, description="edge screening: rejections that cut off a part of the relative graph are undone when the part has "
        "at least this many internal edges agreeing with its absolute poses (a coherent segment of wrong absolute poses)",
    )
    use_residual: bool = Field(True, description="also test the absolute edge's residual against the fused solution (from round 2)")
    residual_floor_mm: float = Field(6.0, ge=0)
    residual_floor_deg: float = Field(2.5, ge=0)
    mask_flag_level: Literal["unreliable", "outlier", "ignore"] = Field(
        "unreliable", description="weight level of frames whose imported mask is flagged"
    )


class AnchorParams(Section):
    """Depth anchors: the model aligned to a frame's masked depth as an extra prior (docs/fusion.md, 'Depth anchors')."""

    enabled: bool = Field(True, description="anchor frames the graph barely observes (no relative edge, or a down-weighted prior)")
    frames: Literal["uncovered", "uncovered_or_unreliable"] = Field(
        "uncovered_or_unreliable", description="which frames get an anchor: those in no accepted relative edge, or also those "
        "whose absolute prior ended below 'reliable'",
    )
    information_scale: float = Field(
        0.1, gt=0, description="scale of J^T J / sigma^2 (the points of one depth image are not independent measurements)")
    use_rotation: bool = Field(
        True, description="false: the anchor informs the object's position only (its rotation marginalised out)")
    min_eigenvalue: float = Field(1.0, gt=0, description="floor of the anchor information's eigenvalues (1/rad^2, 1/m^2)")
    robust_kernel: Literal["none", "huber", "cauchy"] = Field("cauchy", description="robust kernel on anchor priors")
    robust_k: float = Field(5.0, gt=0, description="kernel width (whitened units of a 6-dof factor)")
    voxel_m: float = Field(0.004, gt=0, description="scene voxel (m); also the ICP's Huber scale")
    max_dist_factor: float = Field(2.5, gt=0, description="ICP correspondence distance, in voxels (twice this in the first half)")
    iterations: int = Field(15, ge=1)
    tolerance: float = Field(1e-6, gt=0, description="ICP stops when the update is below this (m; rotations times the model radius)")
    degenerate_ratio: float = Field(
        0.1, gt=0, lt=1, description="ICP takes no step along directions whose normal-matrix eigenvalue (rotations scaled by the "
        "model radius) is below this fraction of the largest: the surface leaves them free (a cylinder's axis)",
    )
    model_points: int = Field(20000, ge=100, description="model surface samples before thinning")
    model_voxel_m: float = Field(0.002, gt=0, description="model thinning voxel (m)")
    grid_cell_m: float = Field(
        0.002, gt=0, description="cell of the model's nearest-point lookup grid (m); the point found is the nearest up to half "
        "a cell diagonal, which point-to-plane residuals on the same surface do not feel")
    seed: int = Field(0, description="seed of the model sampling")
    depth_min_m: float = Field(0.1, ge=0)
    depth_max_m: float = Field(3.0, gt=0)
    mask_erode_px: int = Field(2, ge=0, description="mask erosion before taking depth (mixed-depth silhouette pixels)")
    max_depth_pixels: int = Field(
        80000, ge=1000, description="larger depth images are sampled every s-th pixel (s = ceil(sqrt(pixels / this))) before "
        "back-projection: 640x480 -> every 2nd; the scene voxels hold several pixels either way")
    min_points: int = Field(40, ge=6, description="fewer masked depth points: no anchor")
    min_fitness: float = Field(0.8, ge=0, le=1, description="ICP inlier fraction below which the anchor is not used")
    max_rmse_mm: float = Field(4.0, gt=0, description="point-to-plane RMS residual above which the anchor is not used")
    max_correction_mm: float = Field(20.0, gt=0, description="a larger move from the fused pose is another basin, not a refinement")
    max_correction_deg: float = Field(10.0, gt=0)
    workers: int = Field(2, ge=1, description="worker processes aligning anchors, shared with the relative edges (results do not depend on it)")
    check_frames: int = Field(8, ge=0, description="reliable frames aligned first: if most fail the gates, no anchors (model frame check)")
    witness: bool = Field(
        True, description="a reliable prior that only the chain or residual criterion blames is kept when its own depth "
        "corroborates it (anchors.depth_witness)",
    )
    every_n: int = Field(5, ge=0, description="also anchor every n-th frame (0 = only the frames the graph barely observes)")
    anchor_witnessed: bool = Field(True, description="corroborated priors also get their depth anchor")
    witness_fraction: float = Field(
        0.75, gt=0, description="corroborated = the depth alignment moves the prior by at most this fraction of the blaming "
        "criterion's threshold (mm and deg)",
    )


class FusionParams(Section):
    """Parameters of the fusion stage and of mask import."""

    graph: GraphParams = GraphParams()
    lm: LMParams = LMParams()
    reliability: ReliabilityParams = ReliabilityParams()
    masks: MaskParams = MaskParams()
    anchors: AnchorParams = AnchorParams()
    compute_marginals: bool = Field(True, description="per-frame marginal covariances (gtsam.Marginals)")
