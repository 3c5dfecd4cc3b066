"""The figures a reviewer sees (issue 16): every line drawn has its own legend entry and style, the
detector plot keeps one size whatever the session's length and zooms on a touch, the contour plot holds
every arrow and draws the true profile when it is known."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.lines import Line2D

from hapticli.cli.main import cli
from hapticli.cli.reconstruct import _reference
from hapticli.detection.batch import detect_session
from hapticli.detection.events import ContactInterval
from hapticli.errors import InputError
from hapticli.plots.contour import REFERENCE_STYLE, contour_figure
from hapticli.plots.signals import FIGSIZE, detection_figure
from hapticli.session.reader import load_session

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def _style(line) -> tuple:
    return (line.get_color(), str(line.get_linestyle()), str(line.get_marker()))


@pytest.fixture(scope="module")
def stairs():
    session = load_session(SAMPLE / "stairs.mcap")
    return session, detect_session(session)


def test_every_detector_line_is_in_the_legend_with_a_style_of_its_own(stairs) -> None:
    session, detection = stairs
    rejected = ContactInterval(5.0, 5.3, confirmed=False)  # the stairs have none: add one to draw its style
    detection = dataclasses.replace(detection, intervals=[rejected, *detection.intervals])
    fig = detection_figure(detection, session.ground_truth.t_make)
    legend = fig.legends[0]
    lines = [h for h in legend.legend_handles if isinstance(h, Line2D)]
    handles = {_style(h): h.get_label() for h in lines}
    labels = [t.get_text() for t in legend.get_texts()]
    assert len(set(labels)) == len(labels)
    assert len(handles) == len(lines)  # no two entries share a style
    assert {"tilt break threshold", "rejected make", "tilt make threshold"} <= set(labels)
    for ax in fig.axes:
        for line in ax.get_lines():
            assert _style(line) in handles, (ax.get_title(), _style(line))


def test_the_detector_figure_has_one_size_and_zooms_on_the_first_contact(stairs) -> None:
    _, detection = stairs
    short = dataclasses.replace(detection, intervals=detection.intervals[:1])
    for d in (detection, short):
        fig = detection_figure(d)
        assert tuple(fig.get_size_inches()) == FIGSIZE
        overview, zoom = fig.axes[2], fig.axes[3]  # the acceleration row: left overview, right zoom
        first = detection.intervals[0]
        t0 = float(detection.channels.t[0])
        lo, hi = zoom.get_xlim()
        assert lo < first.t_make - t0 < first.t_break - t0 < hi
        assert hi - lo < 0.1 * np.ptp(overview.get_xlim())


def _circle(n: int = 12, radius: float = 0.04) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    normals = np.column_stack([np.cos(a), np.sin(a)])
    contour = radius * np.column_stack([np.cos(a * 1.0), np.sin(a * 1.0)])
    return [contour], radius * normals, normals


def test_no_arrow_of_the_contour_plot_is_clipped() -> None:
    contours, points, normals = _circle()
    fig = contour_figure(contours, points, normals, ("x", "z"), origin=np.array([0.25, 0.05]))
    fig.canvas.draw()
    ax = fig.axes[0]
    arrows = ax.collections[0]
    tips = arrows.get_offsets() + np.column_stack([arrows.U, arrows.V])
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert (tips[:, 0] > x0).all() and (tips[:, 0] < x1).all() and (tips[:, 1] > y0).all() and (tips[:, 1] < y1).all()
    assert tips[:, 0].max() > 250 + 40  # millimetres, shifted by the origin: the arrows reach past the circle


def test_the_true_profile_is_drawn_when_given_and_named_in_the_legend() -> None:
    contours, points, normals = _circle()
    truth = [np.vstack([contours[0], contours[0][:1]]) * 1.05]
    fig = contour_figure(contours, points, normals, reference=truth, normals_used=False)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert REFERENCE_STYLE["label"] in labels and "measured normals (not used)" in labels
    drawn = [line for line in fig.axes[0].get_lines() if line.get_label() == REFERENCE_STYLE["label"]]
    np.testing.assert_allclose(drawn[0].get_xydata(), truth[0] * 1e3)


def test_a_session_brings_its_reference_to_the_contour_and_a_contacts_file_does_not(tmp_path: Path) -> None:
    mesh = _reference(str(SAMPLE / "stairs.mcap"), None, str(tmp_path / "c.png"))
    assert mesh is not None and mesh.is_watertight
    assert _reference(str(SAMPLE / "stairs_contacts.ply"), None, str(tmp_path / "c.png")) is None
    with pytest.raises(InputError, match="--reference is drawn in the --contour figure"):
        _reference(str(SAMPLE / "stairs_contacts.ply"), str(SAMPLE / "stairs.stl"), None)


def test_reconstruct_draws_the_contour_with_a_reference(tmp_path: Path) -> None:
    png = tmp_path / "c.png"
    args = [SAMPLE / "stairs_contacts.ply", "-o", tmp_path / "m.stl", "--resolution", "32", "--contour", png]
    result = CliRunner().invoke(cli, ["reconstruct", *map(str, args), "--reference", str(SAMPLE / "stairs.stl")])
    assert result.exit_code == 0, result.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
