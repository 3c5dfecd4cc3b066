"""`hapticli info SESSION`: what a session file holds (topics, rates, lost frames, metadata)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import click

from hapticli.cli.common import handle_errors
from hapticli.cli.options import InputFile
from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output
from hapticli.io.outputs import Output, check_outputs
from hapticli.session.schema import PARTS

if TYPE_CHECKING:
    from hapticli.session.events import Event
    from hapticli.session.summary import SessionSummary

LONG_VALUE = 60  # metadata values longer than this (arm TOML text) are shown by their size only


def _utc(t: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d} UTC"


def _print_summary(s: SessionSummary) -> None:
    click.echo(f"file        {s.path}")
    click.echo(f"profile     {s.profile}   (written by {s.library})")
    click.echo(f"duration    {s.duration:.3f} s   ({_utc(s.start)} .. {_utc(s.end)})")
    if s.lost_frames is None:
        click.echo("lost frames unknown (the recording has no BNO055 frame sequence numbers)")
    else:
        share = 100.0 * s.lost_frames / (s.imu_frames + s.lost_frames) if s.imu_frames else 0.0
        click.echo(f"lost frames {s.lost_frames} of {s.imu_frames + s.lost_frames} IMU frames ({share:.2f} %)")
    if s.duplicate_frames or s.reordered_frames or s.device_resets:
        click.echo(
            f"            {s.duplicate_frames} duplicate, {s.reordered_frames} reordered frames, "
            f"{s.device_resets} device reset(s)"
        )
    width = max([len(t.topic) for t in s.topics] + [5])
    twidth = max([len(t.msgtype) for t in s.topics] + [4])
    click.echo(f"\n{'topic':<{width}}  {'type':<{twidth}}  {'messages':>8}  {'rate/Hz':>8}")
    for t in s.topics:
        click.echo(f"{t.topic:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8}  {t.rate:>8.2f}")
    click.echo("\nmetadata")
    for name, record in s.metadata.items():
        for key, value in record.items():
            shown = value if len(value) <= LONG_VALUE and "\n" not in value else f"<{len(value)} characters>"
            click.echo(f"  {name}.{key} = {shown}")
    if s.attachments:
        click.echo("\nattachments")
        for a in s.attachments:
            click.echo(f"  {a['name']}  {a['media_type']}  {a['bytes']} bytes")


def _events(session: Path, kinds: str) -> list[Event]:
    """The session's recorder events of the given kinds (comma-separated; 'all': every kind)."""
    from hapticli.session.reader import load_session

    wanted = {k.strip() for k in kinds.split(",") if k.strip()}
    events = load_session(session, require=("events",)).events
    if "all" in wanted:
        return events
    known = {e.kind for e in events}
    unknown = sorted(wanted - known)
    if unknown or not wanted:
        raise InputError(f"--events: the session has no events of kind {unknown or kinds!r}; it has {sorted(known)}")
    return [e for e in events if e.kind in wanted]


def _print_events(events: list[Event]) -> None:
    """One line an event: session time, kind, the text people read (the fields are in --json)."""
    width = max((len(e.kind) for e in events), default=4)
    click.echo(f"\n{'t/s':>9}  {'kind':<{width}}  text")
    for e in events:
        click.echo(f"{e.t:>9.3f}  {e.kind:<{width}}  {e.text}")


@click.command("info")
@click.argument("session", type=InputFile("a recording", path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON (full metadata values).")
@click.option(
    "--require",
    default="",
    metavar="PARTS",
    help=f"Also decode the session and fail unless it has these parts (comma-separated: {', '.join(PARTS)}).",
)
@click.option(
    "--reference",
    "reference_out",
    type=click.Path(path_type=Path),
    metavar="REFERENCE.stl",
    help="Also write the session's reference mesh (its reference.stl attachment) to this STL file.",
)
@click.option(
    "--events",
    "event_kinds",
    metavar="KINDS",
    help="Also list the recorder's events of these kinds (comma-separated, e.g. choice,explored for why an "
    "exploration went where it went; 'all': every event), with their fields in --json.",
)
@handle_errors
def info(session: Path, as_json: bool, require: str, reference_out: Path | None, event_kinds: str | None) -> None:
    """Topics, message counts and rates, duration, lost IMU frames and metadata of SESSION (a hapticli
    session, any MCAP file, a ROS 2 bag directory or .db3, a ROS 1 .bag)."""
    from hapticli.session.reader import load_session, read_reference_mesh
    from hapticli.session.summary import summarize

    check_outputs([Output("--reference", reference_out, (".stl",))], [session])
    parts = [p.strip() for p in require.split(",") if p.strip()]
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        raise InputError(f"--require: unknown parts {unknown}; choose from {', '.join(PARTS)}")
    summary = summarize(session)
    if reference_out is not None:
        data = read_reference_mesh(session)
        if data is None:
            raise InputError(f"{session}: the session has no reference.stl attachment")
        with atomic_output(reference_out) as tmp:
            tmp.write_bytes(data)
    if parts:
        load_session(session, require=parts)
    events = None if event_kinds is None else _events(session, event_kinds)
    if as_json:
        extra = {} if events is None else {"events": [_event_dict(e) for e in events]}
        click.echo(json.dumps(summary.to_dict() | extra, indent=2))
    else:
        _print_summary(summary)
        if events is not None:
            _print_events(events)


def _event_dict(event: Event) -> dict:
    return {"t": event.t, "kind": event.kind, "text": event.text, "fields": dict(event.fields)}
