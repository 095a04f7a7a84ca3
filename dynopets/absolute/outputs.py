"""Writing and reading the smoother's output folder, and its matplotlib figure.

Folder layout (written atomically, all or nothing)::

    OUT/
      raw.tum          input estimates (frames with one), TUM t tx ty tz qx qy qz qw
      refined.tum      smoothed T_o2c, every frame
      refined.npz      frame_index, t, T_o2c (= T_refined), flags (one label per frame, see below),
                       T_raw, T_refined, velocity, cov (n x n), cov_pose_gtsam (6x6),
                       cov_cross_gtsam ((N-1) x 6x6, consecutive frames), flag_bits,
                       d2, innovation, turned_deg, gate, iterations
      flags.csv        index,t,flag,flags_all,d2,turned_deg
      depth_check.csv  index,score,threshold,support,median_mm,veto (when the depth check ran)

``flag`` is one of ``accepted``, ``rejected_outlier``, ``symmetry_remapped``,
``no_measurement`` (the fusion stage's input vocabulary, precedence in that
order from the right); ``flags_all``/``flag_bits`` keep every bit (a remapped
measurement that was also rejected, for instance).
      summary.json     counts and settings
      innovations.png  innovation time series with the gate and the rejected frames
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from dynopets.absolute.errors import AbsoluteError
from dynopets.absolute.smoother import Flag, SmoothResult, flag_label, flag_names
from dynopets.io import atomic_dir
from dynopets.io.tum import format_tum

_FIELDS = ["frame_index", "t", "T_raw", "T_refined", "velocity", "cov", "cov_pose_gtsam", "cov_cross_gtsam", "d2",
           "innovation", "turned_deg"]


def summary(res: SmoothResult) -> dict:
    """Counts per flag and settings, JSON-ready."""
    return {
        "frames": int(len(res.t)),
        "with_measurement": int(len(res.t) - res.count(Flag.NO_MEASUREMENT)),
        "accepted": res.count(Flag.ACCEPTED),
        "rejected_outlier": res.count(Flag.REJECTED),
        "symmetry_remapped": res.count(Flag.REMAPPED),
        "no_measurement": res.count(Flag.NO_MEASUREMENT),
        "depth_vetoed": res.count(Flag.DEPTH_VETO),
        "gate_chi2_6dof": round(float(res.gate), 6),
        "regate_iterations": int(res.iterations),
    }


def plot_innovations(res: SmoothResult, path: str | os.PathLike, depth_check=None) -> Path:
    """PNG of translation / rotation innovations, Mahalanobis distances and positions over time.

    With ``depth_check`` (:class:`dynopets.absolute.depthcheck.DepthCheck`) a fifth panel shows the
    contradicted fraction per frame, its threshold and the vetoed frames.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = res.t - res.t[0]
    rej = (res.flags & Flag.REJECTED) > 0
    rem = (res.flags & Flag.REMAPPED) > 0
    rows = 4 if depth_check is None else 5
    # fixed margins: tight_layout measured every text box (0.75 s of the 1.5 s plot on 500 frames)
    fig, ax = plt.subplots(rows, 1, figsize=(11, 2.5 * rows), sharex=True,
                           gridspec_kw={"left": 0.075, "right": 0.99, "bottom": 0.45 / (2.5 * rows), "top": 1 - 0.5 / (2.5 * rows),
                                        "hspace": 0.12})
    for i, c in enumerate("xyz"):
        ax[0].plot(t, res.innovation[:, 3 + i] * 1e3, lw=0.8, label=f"t{c}")
        ax[1].plot(t, np.degrees(res.innovation[:, i]), lw=0.8, label=f"r{c}")
    ax[0].set_ylabel("meas - refined (mm)")
    ax[1].set_ylabel("meas - refined (deg)")
    ax[2].semilogy(t, np.maximum(res.d2, 1e-3), ".", ms=3, color="k", label="leave-one-out d²")
    ax[2].axhline(res.gate, color="r", lw=1, label=f"gate {res.gate:.1f}")
    ax[2].plot(t[rej], np.maximum(res.d2[rej], 1e-3), "x", color="r", label="rejected")
    ax[2].plot(t[rem], np.maximum(res.d2[rem], 1e-3), "o", mfc="none", color="b", label="symmetry-remapped")
    ax[2].set_ylabel("d² (6 dof)")
    for i, c in enumerate("xyz"):
        ax[3].plot(t, res.T_raw[:, i, 3], ".", ms=2, alpha=0.5, color=f"C{i}")
        ax[3].plot(t, res.T_refined[:, i, 3], lw=1, color=f"C{i}", label=f"refined {c} (dots: raw)")
    ax[3].set_ylabel("position (m)")
    if depth_check is not None:
        v = np.asarray(depth_check.veto, bool)
        ax[4].plot(t, depth_check.score, ".", ms=3, color="k", label="contradicted fraction of the posed model")
        ax[4].plot(t, depth_check.threshold, color="r", lw=1, label="veto threshold (local)")
        ax[4].plot(t[v], depth_check.score[v], "x", color="r", label="vetoed (never used)")
        ax[4].set_ylim(-0.02, 1.02)
        ax[4].set_ylabel("depth check")
        if depth_check.note:
            ax[4].set_title("no veto: the model is not in the poses' object frame", fontsize=8)
    ax[-1].set_xlabel("time (s)")
    for a in ax:
        a.legend(loc="upper right", fontsize=7, ncol=4)
        a.grid(alpha=0.3)
    fig.suptitle(f"absolute smoother: {res.count(Flag.REJECTED)} rejected ({res.count(Flag.DEPTH_VETO)} by the depth check), "
                 f"{res.count(Flag.REMAPPED)} remapped, {res.count(Flag.NO_MEASUREMENT)} without measurement")
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_result(res: SmoothResult, out: str | os.PathLike, plot: bool = True, depth_check=None) -> Path:
    """Write the output folder atomically (see the module docstring).

    Parameters
    ----------
    res : SmoothResult
    out : path
        Folder; replaced if it exists.
    plot : bool
        Also write ``innovations.png``.
    depth_check : dynopets.absolute.depthcheck.DepthCheck, optional
        Also write ``depth_check.csv`` (index, score, threshold, support, median_mm, veto) and the
        median threshold and veto count in ``summary.json``.

    Returns
    -------
    out : Path
    """
    out = Path(out)
    raw_ok = np.isfinite(res.T_raw[:, 0, 0])
    with atomic_dir(out, replaces=("refined.npz", "refined.tum")) as tmp:
        (tmp / "raw.tum").write_text(format_tum(res.t[raw_ok], res.T_raw[raw_ok]), encoding="utf-8")
        (tmp / "refined.tum").write_text(format_tum(res.t, res.T_refined), encoding="utf-8")
        buf = io.BytesIO()
        labels = np.array([flag_label(f) for f in res.flags])
        np.savez(buf, gate=np.float64(res.gate), iterations=np.int64(res.iterations), T_o2c=res.T_refined,
                 flags=labels, flag_bits=np.asarray(res.flags, np.int64), **{k: getattr(res, k) for k in _FIELDS})
        (tmp / "refined.npz").write_bytes(buf.getvalue())
        lines = ["index,t,flag,flags_all,d2,turned_deg"]
        for i in range(len(res.t)):
            d2 = "" if not np.isfinite(res.d2[i]) else f"{res.d2[i]:.4f}"
            lines.append(f"{res.frame_index[i]},{res.t[i]:.9f},{labels[i]},{flag_names(res.flags[i])},{d2},"
                         f"{res.turned_deg[i]:.3f}")
        (tmp / "flags.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
        doc = summary(res)
        if depth_check is not None:
            def num(x: float, fmt: str) -> str:
                return "" if not np.isfinite(x) else format(x, fmt)

            rows = ["index,score,threshold,support,median_mm,veto"]
            for i in range(len(res.t)):
                rows.append(f"{res.frame_index[i]},{num(depth_check.score[i], '.4f')},{num(depth_check.threshold[i], '.4f')},"
                            f"{int(depth_check.support[i])},{num(depth_check.median_mm[i], '.2f')},{int(depth_check.veto[i])}")
            (tmp / "depth_check.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
            thr = depth_check.threshold[np.isfinite(depth_check.threshold)]
            doc["depth_check"] = {"threshold_median": round(float(np.median(thr)), 4) if len(thr) else None,
                                  "vetoed": int(depth_check.veto.sum()),
                                  "judged": int(np.isfinite(depth_check.score).sum()), "note": depth_check.note}
        (tmp / "summary.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        if plot:
            plot_innovations(res, tmp / "innovations.png", depth_check)
    return out


def read_result(out: str | os.PathLike) -> SmoothResult:
    """Load ``refined.npz`` of an output folder back into a :class:`SmoothResult`."""
    path = Path(out) / "refined.npz"
    if not path.exists():
        raise AbsoluteError(f"{path}: not found; run `dynopets absolute smooth` first")
    z = np.load(path, allow_pickle=False)
    return SmoothResult(**{k: z[k] for k in _FIELDS}, flags=z["flag_bits"], gate=float(z["gate"]),
                        iterations=int(z["iterations"]))
