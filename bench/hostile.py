"""An operator's abort while viewers flood the catalog with heavy queries (a probe found 45–50 of them once
held an abort up for 29–30 s).

Starts `rig-daq serve --sim` as its own process with an operator and N viewers. Each round starts a
short test, waits for it to run and times the operator's POST /runs/{id}/abort (and a GET /rig), first
with the service idle, then with every viewer sending a heavy SELECT again and again (each in a
thread of a process of its own, again at once after an answer and after the Retry-After of a
refusal, as the dashboard does). Prints abort's p50/p99 idle and under the flood, their difference
(goal: p99 under load ≤ idle p99 + 50 ms), GET /rig's, and how the flood's queries were answered
(200 run, 429 refused past the bounds). ``--impatient S``: a refused viewer asks again after S
seconds whatever Retry-After says (a request flood rather than heavy queries).

    python bench/hostile.py [--viewers 45] [--rounds 20] [--impatient 0.05] [--json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import httpx
from _timing import machine, percentile, wait_for_health

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plc_sim.harness import free_port  # noqa: E402
from rig_daq.service.users import UsersFile  # noqa: E402

HEAVY = "SELECT sum(a.range * b.range) FROM range(20000) a, range(20000) b"
TEST = {"wheel": "dual-steel", "braking_power_w": 2500, "free_roll_h": 4, "braking_h": 4}


def flood(url: str, tokens: list[str], stop: multiprocessing.Event, counts: multiprocessing.Queue,
          impatient_s: float | None) -> None:
    """Every viewer's heavy query, again and again, until ``stop``; the answers' statuses counted."""
    seen: Counter[int] = Counter()
    lock = threading.Lock()

    def viewer(token: str) -> None:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=120) as client:
            while not stop.is_set():
                retry_s = 1.0
                try:
                    answer = client.post("/catalog/sql", json={"sql": HEAVY})
                    status, retry_s = answer.status_code, float(answer.headers.get("retry-after", 1))
                except httpx.HTTPError:
                    status = 0
                with lock:
                    seen[status] += 1
                if status != 200:
                    stop.wait(impatient_s if impatient_s is not None else retry_s)

    threads = [threading.Thread(target=viewer, args=(t,), daemon=True) for t in tokens]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    counts.put(dict(seen))


def rounds(client: httpx.Client, n: int) -> tuple[list[float], list[float]]:
    """``n`` tests started and aborted: abort's and GET /rig's times."""
    aborts, rigs = [], []
    for _ in range(n):
        run_id = client.post("/runs", json=TEST).json()["id"]
        while client.get(f"/runs/{run_id}").json().get("phase") in (None, "checks"):
            time.sleep(0.02)
        t0 = time.perf_counter()
        client.get("/rig").raise_for_status()
        rigs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        client.post(f"/runs/{run_id}/abort").raise_for_status()
        aborts.append(time.perf_counter() - t0)
        while client.get("/rig").json().get("state") == "running":
            time.sleep(0.02)
    return aborts, rigs


def ms(values: list[float]) -> dict[str, float]:
    return {"p50_ms": round(1e3 * statistics.median(values), 1), "p99_ms": round(1e3 * percentile(values, 99), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--viewers", type=int, default=45)
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--impatient", type=float, metavar="S", help="ask again S s after a refusal, not after "
                                                                      "its Retry-After")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="rig-daq-hostile-"))
    users = UsersFile(work / "users.json")
    operator = users.add("operator1", "operator")
    viewers = [users.add(f"viewer{i}", "viewer") for i in range(args.viewers)]
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != "RIG_DAQ_TOKEN"}
    server = subprocess.Popen([sys.executable, "-m", "rig_daq", "serve", "--sim", "--speed", "200", "--port",
                               str(port), "--data-dir", str(work / "runs"), "--users", str(work / "users.json")],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {operator}"}, timeout=120) as client:
            wait_for_health(client)
            idle_abort, idle_rig = rounds(client, args.rounds)
            stop, counts = multiprocessing.Event(), multiprocessing.Queue()
            flooding = multiprocessing.Process(target=flood, args=(url, viewers, stop, counts, args.impatient))
            flooding.start()
            time.sleep(2.0)   # the flood under way: every viewer has sent its first query
            loaded_abort, loaded_rig = rounds(client, args.rounds)
            stop.set()
            statuses = counts.get(timeout=300)
            flooding.join(300)
    finally:
        server.terminate()
        server.wait(60)
    figures = {"machine": machine(), "viewers": args.viewers, "rounds": args.rounds, "impatient_s": args.impatient,
               "abort": {"idle": ms(idle_abort), "flood": ms(loaded_abort)},
               "rig": {"idle": ms(idle_rig), "flood": ms(loaded_rig)}, "flood_statuses": statuses}
    figures["abort_p99_over_idle_ms"] = round(figures["abort"]["flood"]["p99_ms"] - figures["abort"]["idle"]["p99_ms"],
                                              1)
    if args.json:
        print(json.dumps(figures, indent=1))
        return
    a, r = figures["abort"], figures["rig"]
    pace = f"again {args.impatient:g} s after a refusal" if args.impatient is not None else "after each Retry-After"
    print(f"{machine()}; {args.viewers} viewers flooding the catalog with heavy queries ({pace}), {args.rounds} "
          "aborts each way")
    print(f"abort:    idle p50 {a['idle']['p50_ms']} ms p99 {a['idle']['p99_ms']} ms; under the flood p50 "
          f"{a['flood']['p50_ms']} ms p99 {a['flood']['p99_ms']} ms: p99 {figures['abort_p99_over_idle_ms']:+.1f} ms "
          "over idle (goal ≤ +50 ms)")
    print(f"GET /rig: idle p99 {r['idle']['p99_ms']} ms; under the flood p99 {r['flood']['p99_ms']} ms")
    print(f"the flood's queries: {statuses.get(200, 0)} ran, {statuses.get(429, 0)} refused (429) past the bounds, "
          f"{sum(v for k, v in statuses.items() if k not in (200, 429))} other")


if __name__ == "__main__":
    main()
