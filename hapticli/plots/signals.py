"""The paper's Fig. 6 for a session: the two channels over time with the detected make/break instants.

Top: tilt of the sensor from its neutral pose (deg), with the make/break thresholds. Bottom: the
gravity-compensated linear acceleration magnitude and the part the arm's own motion does not explain
(what the detector thresholds). Confirmed contacts are shaded, rejected makes dotted, true make times
(simulated sessions) marked at the top.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from hapticli.detection.batch import Detection
from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output


def plot_detection(detection: Detection, path: str | Path, truth_make: np.ndarray | None = None) -> None:
    """Write the figure to `path` (format from its suffix: png, pdf, svg)."""
    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise InputError(f"{path}: the plot must be a .png, .pdf or .svg file")
    ch, th = detection.channels, detection.thresholds
    t0 = float(ch.t[0])
    t = ch.t - t0
    width = float(np.clip((t[-1] - t[0]) / 4.0, 8.0, 48.0))
    fig, (ax_tilt, ax_acc) = plt.subplots(2, 1, sharex=True, figsize=(width, 5.5), constrained_layout=True)
    ax_tilt.plot(t, np.degrees(ch.tilt), color="tab:blue", lw=1.0, label="tilt from neutral")
    ax_tilt.axhline(math.degrees(th.tilt_make), color="tab:blue", ls="--", lw=0.7, label="make / break")
    ax_tilt.axhline(math.degrees(th.tilt_break), color="tab:blue", ls=":", lw=0.7)
    ax_tilt.set_ylabel("angle (deg)")
    ax_acc.plot(t, ch.accel, color="tab:green", lw=0.8, label="|linear acceleration|")
    ax_acc.plot(t, ch.contact_accel, color="0.35", lw=0.6, label="not explained by the arm's motion")
    ax_acc.axhline(th.accel_make, color="tab:green", ls="--", lw=0.7, label="make threshold")
    ax_acc.set_ylabel("acceleration (m/s$^2$)")
    ax_acc.set_xlabel(f"time (s) from {t0:.3f}")
    for iv in detection.intervals:
        a, b = iv.t_make - t0, iv.t_break - t0
        for ax in (ax_tilt, ax_acc):
            if iv.confirmed:
                ax.axvspan(a, b, color="tab:orange", alpha=0.15, lw=0)
                ax.axvline(a, color="tab:red", lw=0.9)
                ax.axvline(b, color="tab:purple", lw=0.9, ls="--")
            else:
                ax.axvline(a, color="0.5", lw=0.7, ls=":")
    if truth_make is not None and len(truth_make):
        ax_tilt.plot(
            np.asarray(truth_make) - t0,
            np.full(len(truth_make), 1.0),
            "v",
            color="k",
            ms=4,
            transform=ax_tilt.get_xaxis_transform(),
            clip_on=False,
            label="true make",
        )
    handles = [
        plt.Line2D([], [], color="tab:red", lw=0.9, label="make"),
        plt.Line2D([], [], color="tab:purple", lw=0.9, ls="--", label="break"),
        plt.Line2D([], [], color="0.5", lw=0.7, ls=":", label="rejected make"),
    ]
    legend = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "fontsize": 8, "frameon": False}
    ax_tilt.legend(handles=ax_tilt.get_legend_handles_labels()[0] + handles, **legend)
    ax_acc.legend(**legend)
    ax_tilt.set_title(f"{len(detection.estimates)} contacts: make and break in both channels")
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=110)
    plt.close(fig)
