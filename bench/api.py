"""The REST service under load: status latency and stream delivery with 50 subscribers.

Starts `rig-daq serve --sim --speed S` as its own process, starts a simulated test, opens 50
server-sent-event streams and polls GET /rig while the test runs. A fifth of the streams are the
dashboard's (`?points=3000`: the run so far, then live) and a fifth of all join late, a third of the
way into the run. Prints GET /rig latency p50/p99 (target p99 < 20 ms), what each subscriber ended
with against what the logger wrote (every one must end with every sample), and whether the logger
lost any sample (thermocouples.csv must hold one row per 0.1 s of test time). Each p99 comes from
about 200 answers, so a run's ratio to the idle p99 is noisy: ``--rounds 5`` prints the median.

    python bench/api.py [--subscribers 50] [--speed 200] [--minutes 20] [--rounds 5]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import multiprocessing
import os
import socket
import statistics
import subprocess
import sys
import threading
import time

import httpx
from _timing import machine, percentile, wait_for_health

from plc_sim.harness import free_port

TOKEN = "bench-token-0123456789"


def subscriber(url: str, run_id: str, counts: dict, done: threading.Event, delay_s: float, query: str) -> None:
    """One stream read from a bare socket and counted from its bytes: 50 of these are 50 lab PCs,
    and httpx's clients (an SSL context each, h11's parser in Python) took 100–220 % of the cores
    as they connected, starving the service they measure. A history event's rows are counted
    from its JSON."""
    time.sleep(delay_s)
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port))) as sock:
        sock.sendall(f"GET /runs/{run_id}/stream{query} HTTP/1.1\r\nHost: {host}\r\nAuthorization: Bearer {TOKEN}"
                     f"\r\nConnection: close\r\n\r\n".encode())
        raw = Dechunked()
        tail = b""
        while not counts.get("end"):
            data = sock.recv(1 << 20)
            if not data:
                break
            text = tail + raw.feed(data)
            cut = text.rfind(b"\n\n") + 2 if b"\n\n" in text else 0   # whole events only
            whole, tail = text[:cut], text[cut:]
            if b"event: history\n" in whole:
                block = whole[whole.index(b"event: history\n"):].split(b"\n\n", 1)[0]
                counts["history_rows"] = len(json.loads(block.split(b"data: ", 1)[1])["series"]["t_s"])
            for kind in (b"thermocouples", b"plc", b"thermal", b"phase", b"end"):
                n = whole.count(b"event: " + kind + b"\n")
                if n:
                    counts[kind.decode()] = counts.get(kind.decode(), 0) + n
    done.set()


class Dechunked:
    """An HTTP/1.1 response's body from its bytes as they come: the headers dropped, the chunked
    transfer coding (RFC 9112 §7.1) undone."""

    def __init__(self) -> None:
        self.buffer, self.in_body, self.left = b"", False, 0

    def feed(self, data: bytes) -> bytes:
        buffer = self.buffer + data
        if not self.in_body:
            if b"\r\n\r\n" not in buffer:
                self.buffer = buffer
                return b""
            head, buffer = buffer.split(b"\r\n\r\n", 1)
            if not head.startswith(b"HTTP/1.1 200"):
                raise RuntimeError(f"the stream was refused: {head.splitlines()[0]!r}")
            self.in_body = True
        out, at, size = [], 0, len(buffer)   # offsets into the buffer: each byte copied once
        while at < size:
            if self.left:   # inside a chunk: its data (its CRLF is skipped below)
                part = buffer[at:at + self.left]
                out.append(part)
                at, self.left = at + len(part), self.left - len(part)
            elif buffer.startswith(b"\r\n", at):
                at += 2
            else:
                end = buffer.find(b"\r\n", at)
                if end < 0:
                    break
                self.left = int(buffer[at:end].split(b";")[0], 16)
                at = end + 2
                if self.left == 0:   # the last chunk
                    at = size
        self.buffer = buffer[at:]
        return b"".join(out)


def subscribers(url: str, run_id: str, specs: list[tuple[float, str]], results: multiprocessing.Queue) -> None:
    """The 50 readers, in a process of their own. They stand for lab PCs on the network, so on this
    machine they run as a batch job (Linux's SCHED_BATCH, their share of the CPU unchanged): a
    reader woken by its data does not preempt the service it is measuring."""
    if hasattr(os, "sched_setscheduler"):
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))   # before its threads: they inherit it
    counts = [dict() for _ in specs]
    done = [threading.Event() for _ in specs]
    threads = [threading.Thread(target=subscriber, args=(url, run_id, counts[i], done[i], delay, query), daemon=True)
               for i, (delay, query) in enumerate(specs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(1800)
    results.put(counts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subscribers", type=int, default=50)
    parser.add_argument("--speed", type=float, default=200.0)
    parser.add_argument("--minutes", type=float, default=20.0, help="free-roll and braking time each (simulated)")
    parser.add_argument("--rounds", type=int, default=1, help="runs, each with its own idle baseline; more than "
                                                              "one prints the ratios' median and range")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    results = [one_run(args) for _ in range(args.rounds)]
    if len(results) > 1:
        ratios = [r["x_idle"] for r in results]
        print(f"over {len(results)} runs: GET /rig p99 {min(r['p99_ms'] for r in results):.1f}–"
              f"{max(r['p99_ms'] for r in results):.1f} ms, {statistics.median(ratios):.1f}× the idle p99 "
              f"(median; {min(ratios):.1f}–{max(ratios):.1f}×); every sample delivered in every run: "
              f"{all(r['all_delivered'] for r in results)}")


def one_run(args: argparse.Namespace) -> dict:
    """One service, its idle baseline, one test with the streams; its figures (printed, and returned)."""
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
        wait_for_health(client)
        idle = []
        for _ in range(200):   # the baseline: the same call with no test and no subscriber
            t0 = time.perf_counter()
            client.get("/rig").raise_for_status()
            idle.append(time.perf_counter() - t0)
            time.sleep(0.01)
        hours = args.minutes / 60
        run_id = client.post("/runs", json={"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": hours,
                                            "braking_h": hours}).json()["id"]
        n = args.subscribers
        late_s = 2 * args.minutes * 60 / args.speed / 3                    # a third of the way into the run
        dashboard = [i % 5 == 0 for i in range(n)]                           # a fifth are the dashboard's streams
        late = [i % 5 == 1 or i % 10 == 5 for i in range(n)]                 # a fifth join late, dashboards among them
        specs = [(late_s if late[i] else 0.0, "?points=3000" if dashboard[i] else "") for i in range(n)]
        # the subscribers read in a process of their own: their parsing must not slow the poller's clock
        results: multiprocessing.Queue = multiprocessing.Queue()
        readers = multiprocessing.Process(target=subscribers, args=(url, run_id, specs, results))
        readers.start()
        latencies, when = [], []
        start = time.monotonic()
        while readers.is_alive() and time.monotonic() - start < 1800:
            t0 = time.perf_counter()
            client.get("/rig").raise_for_status()
            latencies.append(time.perf_counter() - t0)
            when.append(time.monotonic() - start)
            time.sleep(0.05)
        counts = results.get(timeout=60)
        readers.join()
        wall = time.monotonic() - start
        meta = client.get(f"/runs/{run_id}").json()
        rows = list(csv.DictReader(io.StringIO(client.get(f"/runs/{run_id}/files/thermocouples.csv").text)))
        plc_rows = len(list(csv.DictReader(io.StringIO(client.get(f"/runs/{run_id}/files/plc.csv").text))))
    finally:
        server.terminate()
        server.wait(timeout=30)
    times = [float(r["t_s"]) for r in rows]
    gaps = max(b - a for a, b in zip(times, times[1:], strict=False))
    expected = round((times[-1] - times[0]) / 0.1) + 1
    plain = [c.get("thermocouples", 0) for c, d in zip(counts, dashboard, strict=True) if not d]
    pages = [c.get("history_rows", 0) + c.get("plc", 0) for c, d in zip(counts, dashboard, strict=True) if d]
    worst = sorted(zip(latencies, when, strict=True), reverse=True)[:5]
    print("slowest GET /rig: " + ", ".join(f"{1e3 * ms:.0f} ms at {at:.1f} s" for ms, at in worst)
          + f" (the late streams join at {late_s:.1f} s)")
    p50 = statistics.median(latencies) * 1e3
    p99 = percentile(latencies, 99) * 1e3
    print(f"run {meta['outcome']}: {times[-1] / 3600:.2f} h simulated in {wall:.1f} s "
          f"({times[-1] / wall:.0f}× real time; asked {args.speed:g}×), {args.subscribers} subscribers")
    idle_p99 = percentile(idle, 99) * 1e3
    print(f"GET /rig latency over {len(latencies)} requests: p50 {p50:.1f} ms, p99 {p99:.1f} ms (target p99 < 20 ms; "
          f"{p99 / idle_p99:.1f}× the idle service's p99 of {idle_p99:.1f} ms)")
    print(f"logger: {len(rows)} thermocouple rows for {expected} expected 0.1 s samples, largest gap {gaps:.3f} s "
          f"→ {'no sample lost' if len(rows) >= expected and gaps < 0.101 else 'SAMPLES LOST'}")
    print(f"stream: {len(plain)} plain subscribers ({sum(1 for i in range(n) if late[i] and not dashboard[i])} "
          f"late): thermocouple events min {min(plain)}, max {max(plain)} of {len(rows)} written "
          f"({min(plain) / len(rows):.1%} delivered to the slowest)")
    print(f"stream: {len(pages)} dashboard streams ({sum(1 for i in range(n) if late[i] and dashboard[i])} late): "
          f"history rows + live PLC samples min {min(pages)}, max {max(pages)} of {plc_rows} written "
          f"({min(pages) / plc_rows:.1%}); all subscribers saw the end: {all(c.get('end') for c in counts)}")
    figures = {"p50_ms": round(p50, 2), "p99_ms": round(p99, 2), "idle_p99_ms": round(idle_p99, 2),
               "x_idle": round(p99 / idle_p99, 2), "rows": len(rows), "expected": expected,
               "min_delivered": min(plain), "dashboard_min": min(pages), "plc_rows": plc_rows,
               "all_delivered": min(plain) == len(rows) and min(pages) == plc_rows
               and all(c.get("end") for c in counts) and len(rows) >= expected}
    print(json.dumps(figures))
    return figures


if __name__ == "__main__":
    main()
