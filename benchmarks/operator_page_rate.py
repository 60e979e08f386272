"""Does the loop hold 50 Hz with the operator page open? Overruns and rate, page closed vs open.

Starts ``gelloforce serve`` (simulated rig, control process, Viser 3D view) on free
ports, and in alternating phases reads the control process's own counters (ticks and
overruns, from ``/api/control/health``) with no browser, then with the operator page open
in headless Chromium: its websocket telemetry streaming into the page's plots, its
health poll, and Viser's client in the iframe. The web side runs in another process, so
what the page costs the loop is the two cores shared. Target (issue 30): overruns below
0.5 % of ticks and the measured rate within 5 % of 50 Hz with the page open.

    python benchmarks/operator_page_rate.py --seconds 60 --rounds 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._common import cpu_model, use_checkout_tests  # noqa: E402

use_checkout_tests()
from tests.app.browser_support import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    log_in,
    start_serve,
    stop_serve,
)

PASSWORD = "operator-page-benchmark"
#: The loop's target rate (the control process's default).
RATE_HZ = 50.0


def _counters(request: Any) -> tuple[int, int, float]:
    """(tick, overruns, wall time) as the control process last reported them."""
    status = request.get("/api/control/health").json()["status"]
    return int(status["tick"]), int(status["overruns"]), time.monotonic()


def _phase(request: Any, seconds: float) -> dict[str, float]:
    """Ticks, overruns and the tick rate over ``seconds`` of the loop's own counting."""
    tick0, over0, t0 = _counters(request)
    time.sleep(seconds)  # a measurement window, not a wait for a condition
    tick1, over1, t1 = _counters(request)
    ticks = max(tick1 - tick0, 1)
    return {
        "ticks": ticks,
        "overruns": over1 - over0,
        "overrun_pct": 100.0 * (over1 - over0) / ticks,
        "rate_hz": ticks / (t1 - t0),
    }


def main() -> int:
    from playwright.sync_api import sync_playwright

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each phase")
    parser.add_argument("--rounds", type=int, default=3, help="alternations closed/open")
    args = parser.parse_args()
    print(f"CPU: {cpu_model()}")
    results: dict[str, list[dict[str, float]]] = {"closed": [], "open": []}
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        data = Path(tmp) / "data"
        data.mkdir()
        proc, base = start_serve(data, PASSWORD, control=True, viser=True)
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(base_url=base)
            api = context.new_page()
            api.goto("/login")
            log_in(api, PASSWORD, r"/$|/studies")
            deadline = time.monotonic() + 120
            while api.request.get("/api/control/health").json()["state"] != "ready":
                if time.monotonic() > deadline:
                    raise SystemExit("the control process did not come up")
                time.sleep(0.5)
            api.goto("/jobs")  # a page with no telemetry: only this script's polls
            for _ in range(args.rounds):
                results["closed"].append(_phase(api.request, args.seconds))
                page = context.new_page()
                page.goto("/operator")
                page.wait_for_function(
                    "document.querySelector('#ws-state').textContent.includes('live')",
                    timeout=60_000,
                )
                results["open"].append(_phase(api.request, args.seconds))
                page.close()
        finally:
            browser.close()
            stop_serve(proc)
    for label, phases in results.items():
        pct = [p["overrun_pct"] for p in phases]
        rate = [p["rate_hz"] for p in phases]
        print(
            f"operator page {label:>6}: overruns median {statistics.median(pct):.2f} % "
            f"(range {min(pct):.2f}-{max(pct):.2f}), rate median {statistics.median(rate):.2f} Hz "
            f"(range {min(rate):.2f}-{max(rate):.2f}), {len(phases)} x {args.seconds:.0f} s"
        )
    worst = max(p["overrun_pct"] for p in results["open"])
    slowest = min(p["rate_hz"] for p in results["open"])
    holds = worst < 0.5 and slowest >= 0.95 * RATE_HZ
    print(
        f"with the page open: worst overruns {worst:.2f} %, slowest {slowest:.2f} Hz -> "
        f"{'holds' if holds else 'does NOT hold'} 50 Hz (target < 0.5 % overruns, >= 47.5 Hz)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
