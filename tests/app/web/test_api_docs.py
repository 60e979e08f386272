"""/docs and /redoc work offline: their assets come from an installed package (app/web/api_docs.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.app.browser_support import CHROMIUM, CHROMIUM_ARGS, serve


def test_docs_pages_load_nothing_from_a_cdn(client: TestClient) -> None:
    for path, asset in (("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")):
        html = client.get(path).text
        assert f"/docs-static/{asset}" in html and "cdn." not in html and "googleapis" not in html
        js = client.get(f"/docs-static/{asset}")
        assert js.status_code == 200 and len(js.content) > 100_000
    assert "SwaggerUIBundle" in client.get("/docs-static/swagger-ui-bundle.js").text
    assert client.get("/docs-static/swagger-ui.css").status_code == 200


@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium not installed")
def test_swagger_ui_renders_with_no_network_but_the_server(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    with serve(tmp_path / "data", "docs-pass", control=False) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            outside: list[str] = []
            page.on(
                "request",
                lambda r: None if r.url.startswith(base) else outside.append(r.url),
            )
            page.goto(base + "/docs")
            page.wait_for_selector(".swagger-ui .info .title", timeout=30_000)
            assert "gelloforce" in page.locator(".swagger-ui .info .title").inner_text()
            assert page.locator(".opblock").count() > 10  # the operations are listed
            assert outside == []
        finally:
            browser.close()
