"""What 50 streams connecting at once cost the service: GET /rig polled every 2 ms around the burst.

bench/api.py's slowest answers come as its streams connect. There the simulator at ×200 takes
most of a core, so the figure mixes the service's own cost with the machine's load. Here the test
runs at ×5, so the machine is idle: what remains is the service's cost of the connections. The
50 streams are bench/api.py's (bare sockets, a fifth with ``?points=3000``, in a process of their
own). Prints GET /rig's median before the burst, and its largest answer in the second after it,
over ``--rounds`` rounds.

    python bench/api_burst.py [--rounds 3] [--subscribers 50]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import httpx
from _timing import machine, wait_for_health
from api import TOKEN, subscribers

from plc_sim.harness import free_port


def one_round(n: int) -> tuple[float, float]:
    """GET /rig's median before the burst and its largest answer in the second after it (s)."""
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--speed", "5", "--port", str(port),
                               "--data-dir", tempfile.mkdtemp(prefix="rig-daq-bench-")],
                              env={**os.environ, "RIG_DAQ_TOKEN": TOKEN}, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    readers = None
    try:
        client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)
        wait_for_health(client)
        run_id = client.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 1,
                                            "braking_h": 1}).json()["id"]
        while client.get("/rig").json()["t_s"] is None:   # the test has sampled: its stream has items
            time.sleep(0.05)
        answers: list[tuple[float, float]] = []
        stop = time.monotonic() + 2.0

        def poll() -> None:
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                client.get("/rig").raise_for_status()
                answers.append((time.monotonic(), time.perf_counter() - t0))
                time.sleep(0.002)

        poller = threading.Thread(target=poll)
        poller.start()
        time.sleep(0.8)
        burst = time.monotonic()
        specs = [(0.0, "?points=3000" if i % 5 == 0 else "") for i in range(n)]
        readers = multiprocessing.Process(target=subscribers, args=(url, run_id, specs, multiprocessing.Queue()),
                                          daemon=True)
        readers.start()
        poller.join()
    finally:
        if readers is not None:
            readers.kill()
        server.terminate()
        server.wait(timeout=30)
    before = [s for at, s in answers if at < burst]
    after = [s for at, s in answers if burst <= at < burst + 1.0]
    return statistics.median(before), max(after)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--subscribers", type=int, default=50)
    args = parser.parse_args()
    results = [one_round(args.subscribers) for _ in range(args.rounds)]
    print(f"machine: {machine()}")
    for i, (median, worst) in enumerate(results, 1):
        print(f"round {i}: GET /rig median {1e3 * median:.1f} ms before {args.subscribers} streams connect; "
              f"largest in the second after: {1e3 * worst:.1f} ms ({worst / median:.1f}× the median)")
    worst = statistics.median(w for _, w in results)
    print(f"median of the rounds' largest: {1e3 * worst:.1f} ms")


if __name__ == "__main__":
    main()
