"""The live streams' encoding: one item, and a dashboard's history of an 8 h test, against the stdlib.

`rig_daq.live.sse` encodes each item of a run once (at 10 Hz × the pace) and, on the event loop, the
history a dashboard gets as it connects: ten series of up to ``--points`` numbers. The peer is what it
replaced, `json.dumps` over `clean` (NaN → None by a Python walk of every value), run here in the
same command on the same data. Prints each one's median time and the ratio.

    python bench/stream_encode.py [--points 3000] [--repeats 200]
"""

from __future__ import annotations

import argparse
import json
import math

from _timing import machine, median_time

from rig_daq.live import sse
from rig_daq.live_history import History


def clean(value: object) -> object:
    """The peer's walk of every value (what the service did before orjson): NaN and ±inf made None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [clean(v) for v in value]
    return value


def stdlib_sse(kind: str, data: dict) -> bytes:
    """The peer: the stdlib's encoder, NaN made None first (JSON has no NaN)."""
    return f"event: {kind}\ndata: {json.dumps(clean(data))}\n\n".encode()


def eight_hour_history() -> History:
    """An 8 h test's history as the test feeds it: 10 Hz thermocouples, 1 Hz PLC, a camera every 30 s."""
    history = History()
    for second in range(8 * 3600):
        for tenth in range(10):
            t = second + tenth / 10
            history.add("thermocouples", {"t_s": t, "shoe_c": 20 + 0.01 * t, "beam_c": 18 + 0.005 * t})
        if second % 30 == 0:
            history.add("thermal", {"t_s": float(second), "rim_c": 25.5, "tyre_avg_c": 31.25,
                                    "tyre_max_c": math.nan if second % 600 == 0 else 40.0})
        history.add("plc", {"t_s": float(second), "braking_power_w": 2500.0, "driving_power_w": 2610.5,
                            "speed_kmh": 40.0, "axle_force_n": 11500.0})
    return history


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    view = eight_hour_history().view(args.points)
    item = {"t_s": 1234.5, **{f"tc{i}_c": 120.125 + i for i in range(8)}, "shoe_c": 150.2, "beam_c": math.nan,
            "health": "ok"}
    if json.loads(sse("history", view).split(b"data: ", 1)[1]) != json.loads(stdlib_sse("history", view)
                                                                             .split(b"data: ", 1)[1]):
        raise SystemExit("the two encoders disagree on the history: no figure")
    for what, kind, data, repeats in (("one thermocouple item", "thermocouples", item, 50 * args.repeats),
                                      (f"an 8 h history of {len(view['series']['t_s'])} rows × "
                                       f"{len(view['series'])} series", "history", view, args.repeats)):
        ours, text = median_time(repeats, sse, kind, data)
        peer, _ = median_time(repeats, stdlib_sse, kind, data)
        print(f"{what}: {ours * 1e6:.1f} µs (orjson) against {peer * 1e6:.1f} µs (json + clean), "
              f"{peer / ours:.1f}× faster; {len(text):,} bytes")


if __name__ == "__main__":
    main()
