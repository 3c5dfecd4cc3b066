"""The artefact store, local and through fsspec (memory://, which takes the upload and download paths of a
remote store): an artefact counts as made only once its record is there and its data has the recorded
size, so neither a half-written file nor a record without its data is taken from the cache."""

from __future__ import annotations

import pytest

from hapticli.errors import InputError
from hapticli.study.store import Store


def _make(store: Store, name: str, data: bytes) -> None:
    with store.writing(name) as tmp:
        tmp.write_bytes(data)
    store.write_json(f"{name}.json", {"file": {"name": name, "size": len(data)}, "took_s": 1.5})


@pytest.fixture(params=["local", "memory"])
def store(request, tmp_path) -> Store:
    url = str(tmp_path / "store") if request.param == "local" else f"memory://{tmp_path.name}/store"
    store = Store(url)
    store.check()
    return store


def test_an_artefact_is_made_once_its_record_and_data_are_there(store) -> None:
    assert store.made("sessions/a.mcap") is None
    with store.writing("sessions/a.mcap") as tmp:
        assert tmp.suffix == ".mcap"  # writers that go by the suffix see it
        tmp.write_bytes(b"12345")
    assert store.exists("sessions/a.mcap") and store.made("sessions/a.mcap") is None  # no record yet
    store.write_json("sessions/a.mcap.json", {"file": {"name": "sessions/a.mcap", "size": 5}})
    assert store.made("sessions/a.mcap") == {"file": {"name": "sessions/a.mcap", "size": 5}}
    with store.reading("sessions/a.mcap") as path:
        assert path.read_bytes() == b"12345"


def test_a_failed_write_leaves_nothing_that_counts(store) -> None:
    with pytest.raises(RuntimeError), store.writing("meshes/m.ply") as tmp:
        tmp.write_bytes(b"half a mesh")
        raise RuntimeError("killed")
    assert not store.exists("meshes/m.ply")
    assert store.fs.find(store.path("")) == []  # no temporary file left behind either


def test_data_of_another_size_than_recorded_is_not_taken(store) -> None:
    _make(store, "contacts/c.ply", b"abcdef")
    assert store.made("contacts/c.ply")["took_s"] == 1.5
    with store.fs.open(store.path("contacts/c.ply"), "wb") as f:  # truncated behind the store's back
        f.write(b"abc")
    assert store.made("contacts/c.ply") is None
    store.fs.rm(store.path("contacts/c.ply"))
    assert store.made("contacts/c.ply") is None


def test_a_store_pickles_by_its_url_and_reopens(store) -> None:
    import pickle

    _make(store, "scores/s.bin", b"x")
    again = pickle.loads(pickle.dumps(store))
    assert again.url == store.url and again.made("scores/s.bin") is not None


def test_an_unknown_protocol_is_one_clear_error() -> None:
    with pytest.raises(InputError, match="store nosuch://x: "):
        Store("nosuch://x").check()
