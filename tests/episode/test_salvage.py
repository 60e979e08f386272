"""A recording whose process was SIGKILLed keeps its flushed steps (episode/salvage.py;
issue 28: before, such a recording stayed an unlisted ``.partial`` and its steps were
lost to the user)."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gelloforce.episode import (
    EpisodeStep,
    EpisodeWriter,
    list_episodes,
    load_episode,
    verify_episode,
)
from gelloforce.episode.salvage import salvage_folder

#: Writes 130 steps with one 8x8 camera (checkpoints at 50 and 100), then kills itself
#: as a SIGKILL would: no finish, no close, no atexit.
KILLED_RECORDER = """
import os, signal, sys
import numpy as np
from gelloforce.episode.step import EpisodeStep
from gelloforce.episode.writer import EpisodeWriter
w = EpisodeWriter(sys.argv[1], 3, {"top": (8, 8)}, 8, {"task": "nut_assembly", "rate_hz": 50.0})
for i in range(130):
    v = np.full(8, i / 100.0)
    w.append(EpisodeStep(qpos=v, qvel=v, tau_ext_nm=v[:7], action=v, follower_qpos=v,
        follower_qvel=v, leader_present_current_ma=v, leader_goal_current_ma=v,
        leader_torque_nm=v, timestamp_s=i * 0.02, images={"top": np.full((8, 8, 3), i % 256, np.uint8)},
        env_state=np.arange(3.0) + i))
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_killed_recording_keeps_its_flushed_steps(tmp_path: Path) -> None:
    folder = tmp_path / "episodes"
    done = subprocess.run([sys.executable, "-c", KILLED_RECORDER, str(folder)], timeout=120)
    assert done.returncode == -signal.SIGKILL
    assert [p.name for p in folder.iterdir()] == ["episode_3.hdf5.partial"]
    assert list_episodes(folder) == []  # readers refuse partials

    [result] = salvage_folder(folder)
    assert result.episode == folder / "episode_3.hdf5" and result.steps == 100, result
    assert [p.name for p in folder.iterdir()] == ["episode_3.hdf5"]
    assert verify_episode(result.episode)
    episode = load_episode(result.episode)
    meta = episode.metadata
    assert meta["interrupted"] and meta["salvaged_steps"] == 100 and not meta["success"]
    assert meta["task"] == "nut_assembly" and meta["num_steps"] == 100
    assert np.allclose(episode.qpos[:, 0], np.arange(100) / 100.0)
    assert np.allclose(episode.effort[:, :7], (np.arange(100) / 100.0)[:, None])
    assert episode.images["top"][99, 0, 0, 0] == 99
    assert np.allclose(episode.env_state[99], np.arange(3.0) + 99)
    assert salvage_folder(folder) == []  # nothing left to do


def test_an_unreadable_partial_is_left_and_reported(tmp_path: Path) -> None:
    folder = tmp_path / "episodes"
    folder.mkdir()
    junk = folder / "episode_9.hdf5.partial"
    junk.write_bytes(b"not hdf5")
    [result] = salvage_folder(folder)
    assert result.episode is None and "unreadable" in result.reason
    assert junk.exists() and "not salvaged" in result.describe()


def test_the_web_app_salvages_at_start_and_lists_the_episode(tmp_path: Path) -> None:
    """``serve`` after a kill: the interrupted recording is an episode on the operator
    page's list before the control process starts recording again; the CLI does the
    same for any folder."""
    from fastapi.testclient import TestClient

    from gelloforce.app.cli import main
    from gelloforce.app.web import Settings, create_app
    from tests.app.conftest import ADMIN_PASSWORD, login

    settings = Settings(
        data_dir=tmp_path / "data", start_control=False, viser_port=0, admin_password=ADMIN_PASSWORD
    )
    folder = settings.episodes_dir / "operator"
    subprocess.run([sys.executable, "-c", KILLED_RECORDER, str(folder)], timeout=120)
    with TestClient(create_app(settings)) as client:
        login(client)
        names = [e["name"] for e in client.get("/api/control/episodes").json()]
    assert names == ["operator/episode_3.hdf5"]
    other = tmp_path / "other"
    subprocess.run([sys.executable, "-c", KILLED_RECORDER, str(other)], timeout=120)
    assert main(["dataset", "salvage", str(other)]) == 0
    assert verify_episode(other / "episode_3.hdf5")


def _step(i: int) -> EpisodeStep:
    v = np.full(8, i / 100.0)
    return EpisodeStep(
        qpos=v, qvel=v, tau_ext_nm=v[:7], action=v, follower_qpos=v, follower_qvel=v,
        leader_present_current_ma=v, leader_goal_current_ma=v, leader_torque_nm=v,
        timestamp_s=i * 0.02, images={"top": np.full((8, 8, 3), i % 256, np.uint8)},
    )  # fmt: skip


def _fail_once(monkeypatch: pytest.MonkeyPatch, partial: Path, how: str) -> None:
    """Make the one call of the publication named by ``how`` fail, as a disk would."""
    final = partial.with_name(partial.name.removesuffix(".partial"))
    if how == "rename":
        real_replace = os.replace

        def replace(src: object, dst: object, *args: object, **kwargs: object) -> None:
            if Path(str(dst)) == final:
                raise OSError(errno.EIO, "Input/output error")
            real_replace(src, dst, *args, **kwargs)  # type: ignore[arg-type]

        monkeypatch.setattr(os, "replace", replace)
    else:
        real_fsync = os.fsync

        def fsync(fd: int) -> None:
            if os.fstat(fd).st_ino != partial.stat().st_ino:
                real_fsync(fd)
            elif how == "fsync":
                raise OSError(errno.EIO, "Input/output error")
            else:  # another writer publishes the same name while this one syncs
                real_fsync(fd)
                final.write_bytes(b"someone else's file")

        monkeypatch.setattr(os, "fsync", fsync)


@pytest.mark.parametrize("how", ["rename", "fsync", "name taken"])
def test_a_finished_episode_whose_publication_fails_is_kept_and_salvaged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], how: str
) -> None:
    """After the close the file is complete: a failure of the fsync or of the rename, or
    the final name taken meanwhile, must not let the ``with`` block's discard delete it
    (it did: the error said "kept as ...partial" while the file was gone). Salvage then
    publishes it as it is: every row, its own label and digests, not "interrupted"."""
    folder = tmp_path / "episodes"
    partial = folder / "episode_4.hdf5.partial"
    final = folder / "episode_4.hdf5"
    meta = {"task": "t", "rate_hz": 50.0}
    with pytest.raises(OSError) as raised, EpisodeWriter(folder, 4, {"top": (8, 8)}, 8, meta) as w:
        for i in range(73):  # 23 rows after the last checkpoint
            w.append(_step(i))
        _fail_once(monkeypatch, partial, how)
        w.finish(True, {"operator": "p01"})
    monkeypatch.undo()
    assert w.state == "complete" and partial.is_file()
    message = str(raised.value)
    assert f"kept as {partial}" in message and "gelloforce dataset salvage" in message
    w.discard()  # refused: the file is complete
    assert partial.is_file()
    if how == "name taken":
        [result] = salvage_folder(folder)
        assert result.episode is None and "exists already" in result.reason
        assert partial.is_file()  # still there for when the other file is moved away
        final.unlink()

    from gelloforce.app.cli import main

    assert main(["dataset", "salvage", str(partial)]) == 0  # as the error says
    out = capsys.readouterr().out
    assert f"{partial} -> episode_4.hdf5: 73 steps kept (a finished episode" in out
    assert [p.name for p in folder.iterdir()] == ["episode_4.hdf5"]
    assert verify_episode(final)
    episode = load_episode(final)
    assert episode.num_steps == 73 and np.allclose(episode.qpos[:, 0], np.arange(73) / 100.0)
    assert episode.images["top"][72, 0, 0, 0] == 72
    meta = episode.metadata
    assert meta["success"] is True and meta["operator"] == "p01" and "interrupted" not in meta
