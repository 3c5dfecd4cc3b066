"""The paper's Fig. 6 for a session: the detector's two channels with the detected make/break instants,
as an overview of the whole session beside a zoom on one touch.

Top row: tilt of the sensor from its neutral pose (deg) with the make and the break thresholds (the
hysteresis). Bottom row: the gravity-compensated linear acceleration magnitude, the part the arm's own
motion does not explain (what the detector thresholds) and its make threshold. Confirmed contacts are
shaded between make and break, rejected makes dotted grey, true make times (simulated sessions) marked at
the top. The figure has one size whatever the session's length; every line drawn is in the one legend below.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hapticli.detection.batch import Detection
from hapticli.detection.events import ContactInterval
from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output

FIGSIZE = (12.0, 6.0)  # inches, for every session
ZOOM_MARGIN = 0.4  # s shown before the make and after the break of the zoomed touch

STYLES = {
    "tilt": {"color": "tab:blue", "lw": 1.0, "label": "tilt from neutral"},
    "tilt_make": {"color": "tab:blue", "ls": "--", "lw": 0.8, "label": "tilt make threshold"},
    "tilt_break": {"color": "tab:cyan", "ls": "-.", "lw": 0.9, "label": "tilt break threshold"},
    "accel": {"color": "tab:green", "lw": 0.8, "label": "|linear acceleration|"},
    "contact_accel": {"color": "0.3", "lw": 0.6, "label": "not explained by the arm's motion"},
    "accel_make": {"color": "tab:olive", "ls": "--", "lw": 0.8, "label": "acceleration make threshold"},
    "make": {"color": "tab:red", "lw": 0.9, "label": "make"},
    "break": {"color": "tab:purple", "lw": 0.9, "ls": (0, (4, 2)), "label": "break"},
    "rejected": {"color": "0.55", "lw": 0.8, "ls": (0, (1, 2)), "label": "rejected make"},
    "truth": {"color": "k", "marker": "v", "ms": 5, "ls": "none", "label": "true make"},
}


def plot_detection(detection: Detection, path: str | Path, truth_make: np.ndarray | None = None) -> None:
    """Write the figure to `path` (format from its suffix: png, pdf, svg)."""
    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise InputError(f"{path}: the plot must be a .png, .pdf or .svg file")
    fig = detection_figure(detection, truth_make)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=130)
    plt.close(fig)


def detection_figure(detection: Detection, truth_make: np.ndarray | None = None) -> Figure:
    """The figure: overview (left) and zoom on the first contact (right); `truth_make` (K,) s."""
    t0 = float(detection.channels.t[0])
    truth = None if truth_make is None or not len(truth_make) else np.asarray(truth_make) - t0
    fig, grid = plt.subplots(2, 2, figsize=FIGSIZE, width_ratios=(2.3, 1.0), sharex="col", layout="constrained")
    overview, zoom = (grid[0, 0], grid[1, 0]), (grid[0, 1], grid[1, 1])
    for axes in (overview, zoom):
        _channels(axes, detection, t0, truth)
    touch = _touch_to_zoom(detection.intervals)
    n = len(detection.estimates)
    overview[0].set_title(f"{n} contact{'s' if n != 1 else ''}: make and break in both channels", fontsize=10)
    overview[1].set_xlabel(f"time (s) from {t0:.3f}")
    if touch is None:
        zoom[0].set_title("no make event to zoom on", fontsize=10)
    else:
        a, b = touch.t_make - t0 - ZOOM_MARGIN, touch.t_break - t0 + ZOOM_MARGIN
        zoom[1].set_xlim(a, b)
        _fit_y(zoom, detection, t0, (a, b))
        for ax in overview:
            ax.axvspan(a, b, facecolor="none", edgecolor="k", lw=0.8, hatch="....", alpha=0.5)
        kind = "first contact" if touch.confirmed else "first (rejected) make"
        zoom[0].set_title(f"zoom: {kind} ({touch.t_break - touch.t_make:.2f} s)", fontsize=10)
        zoom[1].set_xlabel(f"time (s) from {t0:.3f}")
    drawn = {"rejected": any(not iv.confirmed for iv in detection.intervals), "truth": truth is not None}
    handles = [plt.Line2D([], [], **style) for name, style in STYLES.items() if drawn.get(name, True)]
    handles.append(plt.Rectangle((0, 0), 1, 1, color="tab:orange", alpha=0.2, lw=0, label="contact"))
    handles.append(plt.Rectangle((0, 0), 1, 1, facecolor="none", edgecolor="k", hatch="....", label="zoomed"))
    fig.legend(handles=handles, loc="outside lower center", ncol=6, fontsize=8, frameon=False)
    return fig


def _channels(axes: tuple[Axes, Axes], detection: Detection, t0: float, truth: np.ndarray | None) -> None:
    """Both channels, thresholds and events on (tilt axes, acceleration axes)."""
    ch, th = detection.channels, detection.thresholds
    ax_tilt, ax_acc = axes
    t = ch.t - t0
    ax_tilt.plot(t, np.degrees(ch.tilt), **STYLES["tilt"])
    ax_tilt.axhline(math.degrees(th.tilt_make), **STYLES["tilt_make"])
    ax_tilt.axhline(math.degrees(th.tilt_break), **STYLES["tilt_break"])
    ax_tilt.set_ylabel("tilt (deg)")
    ax_acc.plot(t, ch.accel, **STYLES["accel"])
    ax_acc.plot(t, ch.contact_accel, **STYLES["contact_accel"])
    ax_acc.axhline(th.accel_make, **STYLES["accel_make"])
    ax_acc.set_ylabel("acceleration (m/s$^2$)")
    for iv in detection.intervals:
        a, b = iv.t_make - t0, iv.t_break - t0
        for ax in axes:
            if iv.confirmed:
                ax.axvspan(a, b, color="tab:orange", alpha=0.2, lw=0)
                ax.axvline(a, **STYLES["make"])
                ax.axvline(b, **STYLES["break"])
            else:
                ax.axvline(a, **STYLES["rejected"])
    if truth is not None:  # inside the axes (y 0.96): a marker outside the zoom's window is clipped
        ax_tilt.plot(truth, np.full(len(truth), 0.96), transform=ax_tilt.get_xaxis_transform(), **STYLES["truth"])
    for ax in axes:
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.margins(x=0.01)


def _touch_to_zoom(intervals: list[ContactInterval]) -> ContactInterval | None:
    """The first confirmed contact (the first make event if none was confirmed)."""
    confirmed = [iv for iv in intervals if iv.confirmed]
    return (confirmed or intervals or [None])[0]


def _fit_y(axes: tuple[Axes, Axes], detection: Detection, t0: float, window: tuple[float, float]) -> None:
    """The zoom's y ranges from the samples in its window (and the thresholds), not the whole session's."""
    ch, th = detection.channels, detection.thresholds
    inside = (ch.t - t0 >= window[0]) & (ch.t - t0 <= window[1])
    if not inside.any():
        return
    tilt = np.degrees(np.append(ch.tilt[inside], [th.tilt_make, th.tilt_break]))
    accel = np.append(np.maximum(ch.accel[inside], ch.contact_accel[inside]), th.accel_make)
    axes[0].set_ylim(min(0.0, tilt.min()), 1.1 * tilt.max())
    axes[1].set_ylim(0.0, 1.1 * accel.max())
