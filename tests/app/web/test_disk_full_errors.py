"""Issue 28 item 7: a full data disk gets a clear answer naming the folder and the free
space (507), not ``500 internal error (OperationalError)``, from the API and on a page; nothing stored before is lost, and freeing space brings
the app back without a restart. On a real 4 MiB tmpfs the test mounts (the data folder,
its SQLite database and its WAL on it)."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gelloforce.app.web import Settings, create_app
from tests.app.conftest import ADMIN_PASSWORD, login, study_body
from tests.app.small_disk import fill_disk, mounted_tmpfs


@pytest.fixture
def small_data_dir(tmp_path: Path) -> Iterator[Path]:
    with mounted_tmpfs(tmp_path / "small", "4m") as mount:
        yield mount


def test_a_full_disk_says_so_and_recovers_without_restart(small_data_dir: Path) -> None:
    settings = Settings(
        data_dir=small_data_dir / "data",
        start_control=False,
        viser_port=0,
        admin_password=ADMIN_PASSWORD,
    )
    with TestClient(create_app(settings)) as client:
        client.headers["X-CSRF-Token"] = login(client)
        first = client.post("/api/studies", json=study_body(name="before", practice_duration_s=0))
        assert first.status_code == 201
        sid = first.json()["id"]
        pid = client.post(
            f"/api/studies/{sid}/participants", json={"code": "P01", "consent": True}
        ).json()["id"]
        for action in ("start_practice", "end_practice", "start_trial", "end_trial"):
            client.post(f"/api/participants/{pid}/actions/{action}", json={})
        client.post(f"/api/participants/{pid}/actions/outcome", json={"success": True})

        filler = fill_disk(small_data_dir)
        # Enough rows that SQLite must grow its WAL: the write meets the full disk.
        body = study_body(name="during", protocol="p" * 19_000, practice_duration_s=0)
        refused = client.post("/api/studies", json=body)
        assert refused.status_code == 507, refused.text
        detail = refused.json()["detail"]
        assert "the data disk is full" in detail and str(settings.data_dir) in detail
        assert re.search(r"\d+\.\d MiB free", detail) and "nothing was saved" in detail
        # A page (the study form) shows the same sentence on the error page.
        page = client.get("/studies").text
        csrf = re.search(r'name="csrf_token" value="([^"]+)"', page).group(1)
        form = {"csrf_token": csrf, "name": "form", "task": "nut_assembly", "a_law": "none"}
        form |= {"b_law": "fp", "b_kf": "0.01", "protocol": "p" * 19_000}
        shown = client.post("/studies", data=form, headers={"accept": "text/html"})
        assert shown.status_code == 507 and "the data disk is full" in shown.text

        filler.unlink()  # space again: the same request goes through, no restart
        again = client.post("/api/studies", json=body)
        assert again.status_code == 201, again.text
        names = sorted(s["name"] for s in client.get("/api/studies").json())
        assert names == ["before", "during"]
        # What was stored before the disk filled is all there.
        assert client.get(f"/api/participants/{pid}").json()["code"] == "P01"
