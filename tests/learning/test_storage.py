"""The storage root: local paths and fsspec URLs, commit-last folders, clear errors."""

from __future__ import annotations

import pytest

from gelloforce.learning.storage import Storage, StorageError


def _folder(tmp_path):
    src = tmp_path / "src"
    (src / "sub").mkdir(parents=True)
    (src / "a.bin").write_bytes(b"\x00" * 10)
    (src / "sub" / "b.txt").write_text("b")
    (src / "progress.jsonl").write_text('{"event": "done"}\n')
    return src


@pytest.mark.parametrize("url", ["path", "file", "memory"])
def test_push_then_pull_round_trips_a_folder(tmp_path, url) -> None:
    root = {
        "path": str(tmp_path / "root"),
        "file": f"file://{tmp_path / 'root'}",
        "memory": f"memory://gelloforce-test-{id(tmp_path)}",
    }[url]
    storage = Storage(root)
    assert storage.is_local == (url != "memory")
    storage.push(_folder(tmp_path), "runs/x", commit="progress.jsonl")
    assert storage.exists("runs/x/progress.jsonl") and not storage.exists("runs/y")
    back = tmp_path / "back"
    assert storage.pull("runs/x", back)
    assert (back / "sub" / "b.txt").read_text() == "b"
    assert (back / "a.bin").read_bytes() == b"\x00" * 10
    assert not storage.pull("runs/missing", tmp_path / "none")
    storage.write_text("eval/e.json", "{}")
    assert storage.read_text("eval/e.json") == "{}"


def test_the_commit_file_is_written_last(tmp_path) -> None:
    """Every other file is in place before the commit file appears (what resume tests)."""
    storage = Storage(f"memory://gelloforce-order-{id(tmp_path)}")
    seen: list[str] = []
    mv = storage.fs.mv

    def record_mv(source: str, target: str, **kwargs) -> None:
        seen.append(target.rsplit("/", 1)[-1])
        mv(source, target, **kwargs)

    storage.fs.mv = record_mv
    put_file = storage.fs.put_file
    storage.fs.put_file = lambda lpath, rpath, **kw: (
        seen.append(rpath.rsplit("/", 1)[-1]),
        put_file(lpath, rpath, **kw),
    )
    storage.push(_folder(tmp_path), "runs/x", commit="progress.jsonl")
    assert seen[-1] == "progress.jsonl" and seen[-2].startswith("progress.jsonl.tmp-")
    assert {"a.bin", "b.txt"} <= set(seen[:-2])


@pytest.mark.parametrize("url", ["path", "memory"])
def test_a_half_published_folder_is_replaced_whole(tmp_path, url) -> None:
    """What a dead attempt uploaded (no commit file) does not mix with the next attempt's."""
    root = str(tmp_path / "root") if url == "path" else f"memory://gelloforce-half-{id(tmp_path)}"
    storage = Storage(root)
    storage.write_text("runs/x/snapshots/policy_step7.pt", "from the attempt that died")
    storage.push(_folder(tmp_path), "runs/x", commit="progress.jsonl")
    assert not storage.exists("runs/x/snapshots/policy_step7.pt")
    assert storage.exists("runs/x/sub/b.txt") and storage.exists("runs/x/progress.jsonl")


def test_bad_roots_and_missing_commit_files_are_refused(tmp_path) -> None:
    with pytest.raises(StorageError, match="cannot open storage"):
        Storage("nosuchprotocol://bucket/x")
    with pytest.raises(StorageError, match="empty"):
        Storage("  ")
    with pytest.raises(StorageError, match="not a local path"):
        Storage("memory://x").local_path()
    with pytest.raises(FileNotFoundError, match="no commit file"):
        Storage(tmp_path / "r").push(_folder(tmp_path), "runs/x", commit="missing.json")
