"""Work that grows with an option is refused from an estimate before anything is allocated, with the
estimate and the limit in the message (issue 18: evaluation samples)."""

from __future__ import annotations

from as_user import SAMPLE, cli, one_error


def test_evaluation_samples_beyond_memory_are_refused_from_an_estimate() -> None:
    message = one_error(cli("evaluate", SAMPLE / "stairs.stl", SAMPLE / "stairs.stl", "--samples", 10**11))
    assert "GiB" in message and "limit" in message and "available" in message and "100000000000" in message
