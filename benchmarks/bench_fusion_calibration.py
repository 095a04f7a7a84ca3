"""Are the fusion's information matrices calibrated? Priors, motion edges and relative edges against the truth.

On the stored inputs of ``bench_fusion_sessions.py`` (``--root``; run that first), per session:

* **priors**: the per-axis RMS error of the refined poses on frames the smoother accepted, in the prior's
  frame (``T_o2c_true = T_o2c @ exp(eta)``, rotation about and translation of the object origin; symmetric
  objects mapped to the equivalent pose nearest the truth first), and the information ``1 / rms^2`` that
  error implies, next to the configured ``reliable_information`` and ``prior_rotation_scale``;
* **motion edges** (the smoother's increments, :func:`dynopets.fusion.motion.motion_edges` at scale 1): the
  median NEES ``r^T L r`` against the true increments between accepted frames (6-dof; chi2_6 has median
  5.35), its rotation and translation parts (chi2_3: 2.37), and the scale ``5.35 / median`` that would
  calibrate them, next to the configured ``motion_information_scale``;
* **relative edges** (accepted): the same NEES medians, for comparison (they are used unscaled).

    python benchmarks/bench_fusion_calibration.py --root /tmp/s2/fs
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CHI2_6_MEDIAN, CHI2_3_MEDIAN = 5.348, 2.366


def nees_parts(r: np.ndarray, L: np.ndarray) -> tuple[float, float, float]:
    """Median 6-dof NEES and the medians of its rotation and translation marginals.

    Parameters
    ----------
    r : ndarray, shape (M, 6)
        Errors ``[omega, v]`` in the factors' tangent.
    L : ndarray, shape (M, 6, 6)
        Their information.
    """
    C = np.linalg.pinv(L)
    n6 = np.einsum("ni,nij,nj->n", r, L, r)
    nr = np.einsum("ni,nij,nj->n", r[:, :3], np.linalg.pinv(C[:, :3, :3]), r[:, :3])
    nt = np.einsum("ni,nij,nj->n", r[:, 3:], np.linalg.pinv(C[:, 3:, 3:]), r[:, 3:])
    return float(np.median(n6)), float(np.median(nr)), float(np.median(nt))


def main() -> None:
    from dynopets.absolute.symmetry import SymmetryGroup
    from dynopets.config import load_params
    from dynopets.fusion.inputs import read_absolute
    from dynopets.fusion.motion import motion_edges
    from dynopets.geometry.se3 import inv_T, se3_log
    from dynopets.metrics.session_eval import ground_truth_in_model_frame, nearest_to_truth
    from dynopets.relative.edges import RelativeEdges

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=ROOT / "data" / "bench_fusion_sessions")
    ap.add_argument("--params", type=Path, default=None)
    a = ap.parse_args()
    gp = load_params(a.params).fusion.graph
    print(f"configured: reliable prior {gp.reliable_information:.3g} (rotation x {gp.prior_rotation_scale:g} = "
          f"{gp.reliable_information * gp.prior_rotation_scale:.3g}), motion_information_scale {gp.motion_information_scale:g}")
    print(f"{'session':<24} {'prior rms deg/mm':>17} {'implied info rot/trans':>23}   "
          f"{'motion NEES 6/rot/trans':>24} {'scale':>6}   {'relative NEES 6/rot/trans':>26}")
    scales = []
    for inp in sorted((a.root / "inputs").iterdir()):
        sess = a.root / "sessions" / inp.name
        if not (inp / "smooth" / "refined" / "refined.npz").exists():
            continue
        ap_ = read_absolute(inp / "smooth" / "refined" / "refined.npz")
        sym = SymmetryGroup.from_models_info(inp / "cad" / "model" / "models_info.json")
        gt = ground_truth_in_model_frame(sess, ap_.frame_index, None)
        T = nearest_to_truth(ap_.T_o2c, gt, sym)
        acc = np.array([f == "accepted" for f in ap_.flags])
        eta = se3_log(inv_T(gt) @ T)[acc]
        rms_r, rms_t = np.sqrt(np.mean(eta[:, :3] ** 2)), np.sqrt(np.mean(eta[:, 3:] ** 2))
        me = motion_edges(ap_, ap_.frame_index, ap_.T_o2c, None, 1.0)
        both = acc[me.pa] & acc[me.pb]
        r = se3_log(inv_T(gt[me.pa] @ inv_T(gt[me.pb])) @ me.Z)[both]
        m6, mr, mt = nees_parts(r, me.info[both])
        scales.append(CHI2_6_MEDIAN / m6)
        ed = RelativeEdges.load(inp / "edges" / "edges.npz")
        pos = {int(f): k for k, f in enumerate(ap_.frame_index)}
        k = np.flatnonzero(ed.accepted)
        gi, gj = gt[[pos[int(f)] for f in ed.i[k]]], gt[[pos[int(f)] for f in ed.j[k]]]
        e6, er, et = nees_parts(se3_log(inv_T(gi @ inv_T(gj)) @ ed.Z[k]), ed.info[k])
        print(f"{inp.name:<24} {np.degrees(rms_r):8.3f}/{rms_t * 1e3:6.2f}   {1 / rms_r**2:10.3g}/{1 / rms_t**2:9.3g}   "
              f"{m6:9.2f}/{mr:5.2f}/{mt:5.2f} {scales[-1]:9.2f}   {e6:12.2f}/{er:5.2f}/{et:5.2f}")
    if scales:
        print(f"motion-edge calibrating scale: median {np.median(scales):.2f}, range {min(scales):.2f}-{max(scales):.2f} "
              f"(chi2_6 median {CHI2_6_MEDIAN}, chi2_3 median {CHI2_3_MEDIAN})")


if __name__ == "__main__":
    main()
