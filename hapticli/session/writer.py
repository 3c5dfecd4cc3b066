"""SessionWriter: the recorder's MCAP (ROS 2 profile) output, safe against a killed process and a full disk.

mcap's writer keeps the open chunk in memory, so a recorder killed with SIGKILL would lose everything
since the last full chunk. The chunk is therefore closed and handed to the OS whenever the messages
written since the last flush span `flush_period` seconds of *session* time (FLUSH_PERIOD): the lock-step
bench runs several times faster than real time, so a wall-clock period would lose several session
seconds there. A background thread fsyncs the file every FSYNC_PERIOD wall seconds (and flushes what a
quiet stream left open). A killed recorder so loses at most FLUSH_PERIOD of session time, and `hapticli
recover` rewrites what is on disk into a valid file. One lock serialises every write, because the
recorder writes from its joint, sensor and plan threads.

The file is written in place (hapticli.io.outputs.InPlaceOutput), not through atomic_output: under a
hidden name until it holds a first sample, then at its own name, so that a recording that fails half-way
keeps every message already recorded and a killed one leaves a file that `recover` can repair, while one
that fails before its first sample leaves an existing file untouched. After a write error (a full disk)
nothing more is written, not even the footer: the file ends where the disk did, and `recover` saves it.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from hapticli import __version__
from hapticli.errors import OutputError
from hapticli.io.outputs import InPlaceOutput
from hapticli.samples import ImuSample
from hapticli.session import cdr, schema
from hapticli.session.events import Fields, encode_message
from hapticli.session.ros2_mcap import Ros2Mcap
from hapticli.session.schema import Topic, stamp, to_ns

FLUSH_PERIOD = 0.25  # s of session time a chunk spans at most: what a killed recorder can lose
FSYNC_PERIOD = 0.5  # s of wall-clock time between fsyncs (and flushes of a stream gone quiet)
CHUNK_SIZE = 256 * 1024  # bytes; a chunk is also closed by every periodic flush
SAMPLE_TOPICS = frozenset({schema.IMU.name, schema.JOINT_STATES.name})  # what makes a session worth keeping
_TRUTH_COLOR = {"r": 0.1, "g": 0.8, "b": 0.2, "a": 1.0}  # a true contact's arrow: green
_RIM_COLOR = {"r": 0.9, "g": 0.2, "b": 0.1, "a": 1.0}  # red where the pad rested on its rim


Transform = tuple[str, str, Sequence[float], Sequence[float]]  # parent, child, xyz, quaternion xyzw


def _xyz(v: Sequence[float]) -> dict[str, float]:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


def _header(ns: int, frame_id: str = "") -> dict[str, Any]:
    return {"stamp": stamp(ns), "frame_id": frame_id}


class SessionWriter:
    """Writes one session file; use as a context manager (the footer is written on exit, error or not)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: dict[str, dict[str, str]],
        flush_period: float = FLUSH_PERIOD,
        fsync: bool = True,
        replace: bool = False,
    ) -> None:
        """`flush_period` in session seconds; `replace`: an existing file at `path` may be replaced (it is
        only once this session holds a sample)."""
        self.path = Path(path)
        records = {"hapticli": {"version": __version__}, **metadata}
        for name, record in records.items():
            bad = [k for k, v in record.items() if not isinstance(k, str) or not isinstance(v, str)]
            if bad:
                raise ValueError(f"metadata {name!r}: keys and values must be strings, not {bad}")
        self._output = InPlaceOutput(self.path, replace)
        self._file = self._output.file
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._dirty = False
        self._closed = False
        self._failure: OSError | OutputError | None = None  # the first write error; nothing is written after it
        self._flush_ns = round(flush_period * 1e9)
        self._opened_ns: int | None = None  # stamp of the open chunk's first message (None: no open chunk)
        self._samples = False  # a sample was written: the session is worth keeping
        self._calibration: tuple[int, ...] | None = None
        self._marker_id = 0
        self._fsync = fsync
        try:
            self._out = Ros2Mcap(self._file, CHUNK_SIZE, dict.fromkeys(t.msgtype for t in schema.TOPICS))
            self._mcap = self._out.mcap  # mcap's Writer: its flush() closes the chunk and flushes the file
            for name, record in records.items():
                self._mcap.add_metadata(name, record)
            self._flush()
        except OSError as exc:
            self._output.close(keep=False)
            raise self._disk_error(exc) from None
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="session-flush", daemon=True)
        self._flusher.start()

    # -- the recorder's calls ------------------------------------------------------------------------------

    def write_joint_state(
        self, t: float, names: Sequence[str], position: Sequence[float], velocity: Sequence[float]
    ) -> None:
        if not len(names) == len(position) == len(velocity):
            raise ValueError(f"{len(names)} names, {len(position)} positions, {len(velocity)} velocities")
        ns = to_ns(t)
        data = cdr.joint_state(ns, names, position, velocity)
        with self._lock:
            self._write(schema.JOINT_STATES, data, ns)

    def write_imu(self, sample: ImuSample) -> None:
        ns = to_ns(sample.t)
        lin = np.asarray(sample.linear_acceleration, float)
        grav = np.asarray(sample.gravity, float)
        frame = schema.IMU_FRAME
        imu = cdr.imu(ns, frame, sample.orientation, sample.angular_velocity, lin + grav)
        calibration = tuple(int(c) for c in sample.calibration)
        seq = int(sample.seq)
        with self._lock:
            self._write(schema.IMU, imu, ns, seq)
            self._write(schema.LINEAR_ACCELERATION, cdr.vector3_stamped(ns, frame, lin), ns, seq)
            self._write(schema.GRAVITY, cdr.vector3_stamped(ns, frame, grav), ns, seq)
            if calibration != self._calibration:
                self._calibration = calibration
                self._write(schema.CALIBRATION, _calibration_msg(ns, calibration), ns, seq)

    def write_tf(self, t: float, transforms: Sequence[Transform], static: bool = False) -> None:
        ns = to_ns(t)
        data = cdr.tf_message(ns, transforms)
        with self._lock:
            self._write(schema.TF_STATIC if static else schema.TF, data, ns)

    def write_ground_truth(
        self, t_make: float, t_break: float, point: Sequence[float], normal: Sequence[float], on_rim: bool = False
    ) -> None:
        """A true contact (simulation): an arrow from `point` along `normal`, shown while it lasts; red and
        with the text RIM_TEXT where the pad rested on its rim (its tilt says the rim's, not the surface's)."""
        ns, ns_break = to_ns(t_make), to_ns(t_break)
        if ns_break < ns:
            raise ValueError(f"contact breaks at {t_break} before it is made at {t_make}")
        p = np.asarray(point, float)
        n = np.asarray(normal, float)
        length = float(np.linalg.norm(n))
        if not length > 0.0:
            raise ValueError(f"ground-truth normal {normal} has no direction")
        n = n / length
        with self._lock:
            self._marker_id += 1
            msg = {
                "header": _header(ns, schema.BASE_FRAME),
                "ns": "ground_truth",
                "id": self._marker_id,
                "type": 0,
                "action": 0,  # ARROW, ADD
                "pose": {"orientation": {"w": 1.0}},
                "scale": {"x": 0.001, "y": 0.002, "z": 0.004},  # shaft and head diameter, head length
                "color": _RIM_COLOR if on_rim else _TRUTH_COLOR,
                "text": schema.RIM_TEXT if on_rim else "",
                "lifetime": stamp(ns_break - ns),
                "points": [_xyz(p), _xyz(p + schema.ARROW_LENGTH * n)],
            }
            self._write(schema.GROUND_TRUTH, msg, ns)

    def write_event(self, t: float, kind: str, text: str, fields: Fields | None = None) -> None:
        """An event: its kind, a line of text for people and machine-readable fields (session/events.py)."""
        ns = to_ns(t)
        msg = {"stamp": stamp(ns), "level": 20, "name": kind, "msg": encode_message(text, fields)}  # level INFO
        with self._lock:
            self._write(schema.EVENTS, msg, ns)

    def attach_reference(self, stl_bytes: bytes) -> None:
        """The object's true mesh (in the base frame), as the attachment `reference.stl`."""
        now = time.time_ns()
        with self._lock:
            self._check_open()
            try:
                self._mcap.add_attachment(now, now, schema.REFERENCE_ATTACHMENT, "model/stl", bytes(stl_bytes))
            except OSError as exc:
                raise self._failed(exc) from None
            self._dirty = True

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS now (writing does this regularly)."""
        with self._lock:
            self._check_open()
            try:
                self._flush()
            except OSError as exc:
                raise self._failed(exc) from None

    @property
    def samples(self) -> bool:
        """Whether a sample (IMU frame or joint state) was written: what makes a session worth keeping."""
        return self._samples

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return dict(self._counts)

    # -- life cycle ----------------------------------------------------------------------------------------

    def close(self, keep: bool = True) -> None:
        """Write the summary and footer and put the file at its name; idempotent. `keep=False` (nothing
        worth keeping was recorded) removes the file instead and leaves an existing one untouched. After a
        write error no footer is written; the file is kept if it holds samples."""
        if self._closed:
            return
        self._stop.set()
        self._flusher.join()
        with self._lock:
            self._closed = True
            keep = keep and (self._failure is None or self._samples)
            try:
                if keep and self._failure is None:
                    self._mcap.finish()
                    self._file.flush()
                    if self._fsync:
                        os.fsync(self._file.fileno())
            except OSError as exc:
                self._failure = exc
            finally:
                self._output.close(keep=keep)
            if self._failure is not None:
                raise self._disk_error(self._failure)

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            self.close()
            return
        with contextlib.suppress(OutputError):  # the error that ends the block is the one to report
            self.close(keep=self._samples)

    # -- internals -----------------------------------------------------------------------------------------

    def _disk_error(self, exc: OSError | OutputError) -> OutputError:
        what = exc if isinstance(exc, OutputError) else f"cannot write session file {self.path}: {exc.strerror or exc}"
        if not self._samples:
            return OutputError(f"{what}; nothing was recorded")
        return OutputError(
            f"{what}; it keeps what was recorded until then: `hapticli recover {self.path} -o FIXED.mcap` saves it"
        )

    def _failed(self, exc: OSError | OutputError) -> OutputError:
        """Remember the first write error (nothing is written after it) and make it one line."""
        if self._failure is None:
            self._failure = exc
        return self._disk_error(self._failure)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"session {self.path} is already closed")
        if self._failure is not None:
            raise self._disk_error(self._failure)

    def _write(self, topic: Topic, msg: dict[str, Any] | bytes, ns: int, sequence: int = 0) -> None:
        """One message: a dict for mcap_ros2 to encode from its definition, or bytes already CDR-encoded
        (session/cdr.py). Caller holds the lock."""
        self._check_open()
        try:
            if self._opened_ns is not None and ns - self._opened_ns >= self._flush_ns:
                self._flush()  # before, not after: the messages of one sample (one stamp) share a chunk
            self._out.write(topic, msg, ns, sequence)
            self._counts[topic.name] += 1
            self._dirty = True
            self._samples = self._samples or topic.name in SAMPLE_TOPICS
            if self._opened_ns is None:
                self._opened_ns = ns
        except (OSError, OutputError) as exc:  # disk full, file system gone: the caller stops the arm, reports it
            raise self._failed(exc) from None

    def _flush(self) -> None:
        """Close the chunk, hand it to the OS, and put the file at its name once it holds a sample."""
        self._mcap.flush()
        self._dirty = False
        self._opened_ns = None
        if self._samples:
            self._output.keep()

    def _flush_loop(self) -> None:
        while not self._stop.wait(FSYNC_PERIOD):
            with self._lock:
                if self._closed or self._failure is not None:
                    return
                try:
                    if self._dirty:
                        self._flush()
                except (OSError, OutputError) as exc:
                    self._failure = exc
                    return
            if self._fsync:  # outside the lock: the disk's latency must not stall the recorder's threads
                try:
                    os.fsync(self._file.fileno())
                except OSError as exc:
                    with self._lock:
                        self._failure = self._failure or exc
                    return


def _calibration_msg(ns: int, calibration: tuple[int, ...]) -> dict[str, Any]:
    """BNO055 calibration as diagnostics: OK once the fusion (sys) is fully calibrated, WARN before."""
    values = dict(zip(schema.CALIBRATION_KEYS, calibration, strict=True))
    return {
        "header": _header(ns, schema.IMU_FRAME),
        "status": [
            {
                "level": 0 if values["sys"] == 3 else 1,
                "name": "bno055 calibration",
                "message": " ".join(f"{k} {v}/3" for k, v in values.items()),
                "hardware_id": "bno055",
                "values": [{"key": k, "value": str(v)} for k, v in values.items()],
            }
        ],
    }
