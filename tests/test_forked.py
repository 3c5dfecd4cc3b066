"""gpis.forked: work split over forked processes, and the local experts fitted and evaluated that way.

A fork is only taken in a process with one thread, and pytest's may have others (a test's bench, a Dask
client), so the cases that must fork run in a fresh interpreter of their own."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import threading

import pytest

from hapticli.errors import NumericalError
from hapticli.forked import forked_map

PRELUDE = """
import json, os, signal
from hapticli.forked import forked_map, can_fork

def children_left():
    try:
        os.waitpid(-1, os.WNOHANG)
        return True
    except ChildProcessError:
        return False
"""


def run_script(body: str) -> dict:
    """Run `body` in a fresh interpreter (a single thread, so forked_map forks); its last stdout line is JSON."""
    script = PRELUDE + textwrap.dedent(body)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_parts_run_in_children_and_come_back_in_order() -> None:
    out = run_script(
        """
        assert can_fork()
        results = forked_map(lambda p: (p * p, os.getpid()), [3, 4, 5])
        print(json.dumps({"results": results, "me": os.getpid()}))
        """
    )
    values, pids = zip(*out["results"], strict=True)
    assert list(values) == [9, 16, 25]
    assert pids[0] == out["me"]  # the first part runs here
    assert len({*pids[1:], out["me"]}) == 3  # each other part in a child of its own


def test_a_childs_error_is_raised_here_after_every_child_ended() -> None:
    out = run_script(
        """
        from hapticli.errors import NumericalError
        def fn(p):
            if p == 2:
                raise NumericalError(f"part {p} failed")
            return p
        try:
            forked_map(fn, [1, 2, 3])
            raised = None
        except NumericalError as exc:
            raised = str(exc)
        left = children_left()
        print(json.dumps({"raised": raised, "children left": left}))
        """
    )
    assert out == {"raised": "part 2 failed", "children left": False}


def test_a_child_that_dies_and_an_error_that_does_not_pickle_are_reported() -> None:
    out = run_script(
        """
        from hapticli.errors import NumericalError
        class Odd(Exception):
            def __reduce__(self):
                raise TypeError("not picklable")
        def killed(p):
            if p:
                os.kill(os.getpid(), signal.SIGKILL)
            return p
        def killed_while_writing(p):
            if p:  # a result too large for the pipe: the child blocks writing it, and is killed there
                signal.signal(signal.SIGALRM, lambda *_: os.kill(os.getpid(), signal.SIGKILL))
                signal.setitimer(signal.ITIMER_REAL, 0.2)
                return b"x" * (1 << 22)
            import time
            time.sleep(1.0)  # the parent reads only after its own part
            return p
        def odd(p):
            if p:
                raise Odd("a strange failure")
            return p
        said = []
        for fn in (killed, killed_while_writing, odd):
            try:
                forked_map(fn, [0, 1])
                said.append(None)
            except NumericalError as exc:
                said.append(str(exc))
        print(json.dumps(said))
        """
    )
    assert out[0].startswith("a worker process ended without a result")
    assert out[1].startswith("a worker process ended without a result")
    assert out[2] == "Odd: a strange failure"


def test_with_other_threads_running_every_part_runs_here() -> None:
    """A fork would copy the locks that other threads hold as held: with a second thread alive nothing forks."""
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        pids = forked_map(lambda p: os.getpid(), [0, 1, 2])
    finally:
        stop.set()
        other.join()
    assert pids == [os.getpid()] * 3


def test_an_error_here_is_raised_as_it_is() -> None:
    with pytest.raises(NumericalError, match="bad part"):
        forked_map(lambda p: (_ for _ in ()).throw(NumericalError("bad part")), [0])


def test_local_experts_forked_equal_the_serial_fit_bitwise() -> None:
    """The experts fitted and evaluated in two processes give exactly what one process gives: the values,
    gradients and variances, and the outlier test's residuals."""
    out = run_script(
        """
        import threading
        import numpy as np
        import hapticli.forked as forked
        from hapticli.gpis.hyper import Hyper
        from hapticli.gpis.local import fit_local
        forks = []
        start = forked._start
        forked._start = lambda fn, part: forks.append(1) or start(fn, part)
        rng = np.random.default_rng(3)
        n = rng.normal(size=(900, 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        p = 0.05 * n * (1 + 0.2 * n[:, :1] ** 2)
        x = rng.uniform(-0.07, 0.07, size=(40000, 3))
        def run():
            m = fit_local(p, n, Hyper(), leaf_size=40, residuals=True)
            f, g, v = m(x, grad=True, var=True)
            return f, g, v, m.residuals, m(x)
        forked_run = run()
        did_fork = len(forks)
        stop = threading.Event()
        other = threading.Thread(target=stop.wait)
        other.start()
        serial_run = run()
        stop.set()
        other.join()
        same = [bool(np.array_equal(a, b)) for a, b in zip(forked_run, serial_run)]
        print(json.dumps({"forks": did_fork, "serial forks": len(forks) - did_fork, "same": same}))
        """
    )
    assert out["forks"] >= 3  # the fit and both evaluations were split
    assert out["serial forks"] == 0
    assert out["same"] == [True] * 5


def test_a_pending_call_runs_in_a_child_and_its_error_is_raised_at_its_result() -> None:
    out = run_script(
        """
        from hapticli.errors import NumericalError
        from hapticli.forked import Pending
        with Pending(lambda a, b: (a + b, os.getpid()), 2, 3) as done:
            value, pid = done.result()
        with Pending(lambda: (_ for _ in ()).throw(NumericalError("no faces"))) as failed:
            pass  # left without asking: the child is still waited for
        try:
            failed.result()
            said = None
        except NumericalError as exc:
            said = str(exc)
        left = children_left()
        print(json.dumps({"value": value, "elsewhere": pid != os.getpid(), "said": said, "children left": left}))
        """
    )
    assert out == {"value": 5, "elsewhere": True, "said": "no faces", "children left": False}


def test_a_pending_call_with_other_threads_running_runs_here_at_once() -> None:
    from hapticli.forked import Pending

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        with Pending(os.getpid) as here:
            assert here.result() == os.getpid()
    finally:
        stop.set()
        other.join()


def test_sharp_features_split_over_processes_equal_the_serial_moves_bitwise() -> None:
    """sharpen's per-vertex steps run in one part per core: forked or in-process, the same vertices."""
    out = run_script(
        """
        import threading
        import numpy as np
        import trimesh
        import hapticli.forked as forked
        from hapticli.meshing.faces import contact_faces
        from hapticli.meshing.sharp import sharpen
        forks = []
        start = forked._start
        forked._start = lambda fn, part: forks.append(1) or start(fn, part)
        box = trimesh.creation.box((0.1, 0.08, 0.06))
        points, face = trimesh.sample.sample_surface_even(box, 400, seed=1)
        normals = box.face_normals[face]
        rounded = trimesh.creation.icosphere(4).apply_scale((0.055, 0.045, 0.035))  # a smooth field's guess
        found = contact_faces(points, normals, np.radians(5.0), 0.0005)
        moved, count = sharpen(rounded, points, normals, found)
        did_fork = len(forks)
        stop = threading.Event()
        other = threading.Thread(target=stop.wait)
        other.start()
        serial, serial_count = sharpen(rounded, points, normals, found)
        stop.set()
        other.join()
        same = bool(np.array_equal(moved.vertices, serial.vertices)) and count == serial_count
        print(json.dumps({"forks": did_fork, "moved": count, "same": same}))
        """
    )
    assert out["forks"] >= 1 and out["moved"] > 100
    assert out["same"]
