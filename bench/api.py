"""The REST service under load: status latency and stream delivery with 50 subscribers.

Starts `rig-daq serve --sim --speed S` as its own process, starts a simulated test, opens 50
server-sent-event streams and polls GET /rig while the test runs. Prints GET /rig latency p50/p99
(target p99 < 20 ms), events delivered per subscriber against what the logger wrote, and whether
the logger lost any sample (thermocouples.csv must hold one row per 0.1 s of test time).

    python bench/api.py [--subscribers 50] [--speed 200] [--minutes 20]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import statistics
import subprocess
import sys
import threading
import time

import httpx

from plc_sim.harness import free_port

TOKEN = "bench-token"


def subscriber(url: str, run_id: str, counts: dict, done: threading.Event) -> None:
    """Counts events by kind from the raw bytes (cheap, so the bench's own threads do not
    skew the latency it measures)."""
    headers = {"Authorization": f"Bearer {TOKEN}"}
    tail = b""
    with httpx.Client(base_url=url, headers=headers, timeout=None) as client, \
            client.stream("GET", f"/runs/{run_id}/stream") as response:
        for chunk in response.iter_bytes():
            text = tail + chunk
            cut = text.rfind(b"\n\n") + 2
            whole, tail = text[:cut], text[cut:]
            for kind in (b"thermocouples", b"plc", b"thermal", b"phase", b"end"):
                n = whole.count(b"event: " + kind + b"\n")
                if n:
                    counts[kind.decode()] = counts.get(kind.decode(), 0) + n
            if counts.get("end"):
                break
    done.set()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subscribers", type=int, default=50)
    parser.add_argument("--speed", type=float, default=200.0)
    parser.add_argument("--minutes", type=float, default=20.0, help="free-roll and braking time each (simulated)")
    args = parser.parse_args()
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {**os.environ, "RIG_DAQ_TOKEN": TOKEN}
    import tempfile
    data = tempfile.mkdtemp(prefix="rig-daq-bench-")
    server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--speed", str(args.speed),
                               "--port", str(port), "--data-dir", data], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)
        for _ in range(200):
            try:
                client.get("/health")
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        hours = args.minutes / 60
        run_id = client.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": hours,
                                            "braking_h": hours}).json()["id"]
        counts = [dict() for _ in range(args.subscribers)]
        finished = [threading.Event() for _ in range(args.subscribers)]
        threads = [threading.Thread(target=subscriber, args=(url, run_id, counts[i], finished[i]), daemon=True)
                   for i in range(args.subscribers)]
        for t in threads:
            t.start()
        latencies = []
        start = time.monotonic()
        while not all(f.is_set() for f in finished) and time.monotonic() - start < 1800:
            t0 = time.perf_counter()
            client.get("/rig").raise_for_status()
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.05)
        wall = time.monotonic() - start
        meta = client.get(f"/runs/{run_id}").json()
        rows = list(csv.DictReader(io.StringIO(client.get(f"/runs/{run_id}/files/thermocouples.csv").text)))
    finally:
        server.terminate()
        server.wait(timeout=30)
    times = [float(r["t_s"]) for r in rows]
    gaps = max(b - a for a, b in zip(times, times[1:], strict=False))
    expected = round((times[-1] - times[0]) / 0.1) + 1
    delivered = [c.get("thermocouples", 0) for c in counts]
    latencies.sort()
    p50 = statistics.median(latencies) * 1e3
    p99 = latencies[int(0.99 * (len(latencies) - 1))] * 1e3
    print(f"run {meta['outcome']}: {times[-1] / 3600:.2f} h simulated in {wall:.1f} s "
          f"({times[-1] / wall:.0f}× real time; asked {args.speed:g}×), {args.subscribers} subscribers")
    print(f"GET /rig latency over {len(latencies)} requests: p50 {p50:.1f} ms, p99 {p99:.1f} ms (target p99 < 20 ms)")
    print(f"logger: {len(rows)} thermocouple rows for {expected} expected 0.1 s samples, largest gap {gaps:.3f} s "
          f"→ {'no sample lost' if len(rows) >= expected and gaps < 0.101 else 'SAMPLES LOST'}")
    print(f"stream: thermocouple events per subscriber min {min(delivered)}, median "
          f"{statistics.median(delivered):.0f}, max {max(delivered)} of {len(rows)} written "
          f"({min(delivered) / len(rows):.1%} delivered to the slowest); "
          f"all subscribers saw the end: {all(c.get('end') for c in counts)}")
    print(json.dumps({"p50_ms": round(p50, 2), "p99_ms": round(p99, 2), "rows": len(rows), "expected": expected,
                      "min_delivered": min(delivered)}))


if __name__ == "__main__":
    main()
