"""Does telemetry fan-out to browsers slow the control loop? Tick p99 with 0 and 20 clients.

Starts ``gelloforce serve`` (simulated rig, no 3D view) on free ports, then measures the
control loop's own per-tick work time (sum of the ``stage_us`` the loop publishes with
every sample) from a direct ZeroMQ subscription, first with no browser subscribed, then
with N websocket clients on ``/ws/telemetry?rate_hz=50`` (logged in like a browser).
Target: the two p99 values within 10 % of each other.

    python benchmarks/telemetry_fanout.py --seconds 20 --clients 20 --rounds 4
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PASSWORD = "benchmark-password"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(data_dir: Path) -> tuple[subprocess.Popen[bytes], str, str]:
    port, telemetry = _free_port(), f"tcp://127.0.0.1:{_free_port()}"
    env = dict(os.environ, GELLOFORCE_ADMIN_PASSWORD=PASSWORD)
    env["GELLOFORCE_CONTROL_COMMAND"] = f"tcp://127.0.0.1:{_free_port()}"
    env["GELLOFORCE_CONTROL_TELEMETRY"] = telemetry
    argv = [sys.executable, "-m", "gelloforce.app.cli", "serve", "--data-dir", str(data_dir)]
    argv += ["--port", str(port), "--viser-port", "0"]
    proc = subprocess.Popen(
        argv, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    return proc, f"127.0.0.1:{port}", telemetry


def _login(host: str) -> str:
    """Log in through the form like a browser; returns the session cookie header."""
    import httpx

    with httpx.Client(base_url=f"http://{host}") as http:
        deadline = time.monotonic() + 120
        while True:
            try:
                page = http.get("/login")
                health_ok = page.status_code == 200
            except httpx.TransportError:
                health_ok = False
            if health_ok:
                break
            if time.monotonic() > deadline:
                raise SystemExit("server did not come up")
            time.sleep(0.5)
        token = re.search(r'name="csrf_token" value="([^"]+)"', page.text).group(1)
        http.post("/login", data={"username": "admin", "password": PASSWORD, "csrf_token": token})
        while http.get("/api/control/health").json()["state"] != "ready":
            time.sleep(0.5)
        return "; ".join(f"{k}={v}" for k, v in http.cookies.items())


def _tick_times_us(telemetry: str, seconds: float) -> np.ndarray:
    """Per-tick work of the control loop (sum of its stages), as it reports it."""
    from gelloforce.control.ipc import TelemetrySubscriber

    work = []
    with TelemetrySubscriber(telemetry) as sub:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            sample = sub.recv(timeout_s=0.2)
            if sample is not None and sample.stage_us:
                work.append(sum(sample.stage_us.values()))
    return np.asarray(work)


async def _clients(host: str, cookie: str, n: int, stop: asyncio.Event) -> list[int]:
    from websockets.asyncio.client import connect

    counts = [0] * n

    async def one(i: int) -> None:
        async with connect(
            f"ws://{host}/ws/telemetry?rate_hz=50", additional_headers={"Cookie": cookie}
        ) as ws:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), 0.5)
                    counts[i] += 1
                except TimeoutError:
                    pass

    tasks = [asyncio.create_task(one(i)) for i in range(n)]
    await stop.wait()
    await asyncio.gather(*tasks, return_exceptions=True)
    return counts


def _alternate(
    host: str, cookie: str, telemetry: str, n: int, seconds: float, rounds: int
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Interleave the two phases (0 clients, n clients) so background load hits both alike."""

    async def run() -> tuple[np.ndarray, np.ndarray, list[int]]:
        base, loaded, counts = [], [], [0] * n
        for _ in range(rounds):
            base.append(await asyncio.to_thread(_tick_times_us, telemetry, seconds / rounds))
            stop = asyncio.Event()
            clients = asyncio.create_task(_clients(host, cookie, n, stop))
            await asyncio.sleep(1.0)  # let every client connect before measuring
            loaded.append(await asyncio.to_thread(_tick_times_us, telemetry, seconds / rounds))
            stop.set()
            counts = [a + b for a, b in zip(counts, await clients, strict=True)]
        return np.concatenate(base), np.concatenate(loaded), counts

    return asyncio.run(run())


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=20.0, help="measurement time per phase")
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=4, help="alternations of the two phases")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        proc, host, telemetry = _start_server(Path(tmp) / "data")
        try:
            cookie = _login(host)
            base, loaded, counts = _alternate(
                host, cookie, telemetry, args.clients, args.seconds, args.rounds
            )
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(30)
    p99_0, p99_n = np.percentile(base, 99), np.percentile(loaded, 99)
    ratio = p99_n / p99_0
    for label, work, p99 in (
        ("0 clients", base, p99_0),
        (f"{args.clients} clients", loaded, p99_n),
    ):
        print(
            f"control-loop tick work, {label:>10}: p99 {p99 / 1000:.3f} ms, "
            f"p50 {np.median(work) / 1000:.3f} ms ({work.size} ticks)"
        )
    connected_s = args.seconds + args.rounds * 1.0
    rate = sum(counts) / connected_s / max(len(counts), 1)
    print(f"browser clients received {sum(counts)} samples ({rate:.1f} per client per second)")
    print(f"ratio {ratio:.3f} -> {'within' if abs(ratio - 1) <= 0.10 else 'NOT within'} 10 %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
