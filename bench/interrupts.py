"""Ctrl-C drills next to a CPU burner: `rig-daq run --sim` interrupted at random moments of every
phase (rig_testdata.interrupts), every core kept busy, and the tally printed: how many ended with
the three safe-stop confirmations, how many with the note that the PLC's watchdog takes over, how
many otherwise (a failure, listed with its events). Every fifth drill sends a second Ctrl-C during
the safe stop.

    python bench/interrupts.py [--runs 20] [--burners N] [--seed 0]
"""

from __future__ import annotations

import argparse
import random
import tempfile
import time
from collections import Counter
from pathlib import Path

from _timing import machine

from rig_testdata.interrupts import PHASES, burning, interrupt


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--burners", type=int, help="spinning processes (default: one per core)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    tally: Counter[tuple[str, str]] = Counter()
    failures = []
    started = time.monotonic()
    print(f"machine: {machine()}; {args.runs} drills, burners: {args.burners or 'one per core'}")
    with burning(args.burners):
        for i in range(args.runs):
            phase = PHASES[i % len(PHASES)]
            with tempfile.TemporaryDirectory(prefix="rig-daq-drill-") as out:
                drill = interrupt(Path(out), phase, rng, twice=i % 5 == 4)
            verdict = "confirmed" if drill.ok and drill.confirmed else "watchdog" if drill.ok else "FAILED"
            tally[(drill.hit or "none", verdict)] += 1
            print(f"{i + 1:3d}  aimed {phase:9s} hit {drill.hit or '—':9s} t {drill.at_t_s or 0:7.1f} s  "
                  f"{'twice ' if i % 5 == 4 else '      '}{verdict}", flush=True)
            if verdict == "FAILED":
                failures.append((drill.ending, drill.stderr[-1500:]))
    print(f"\n{'phase':10s} {'confirmed':>9s} {'watchdog':>9s} {'FAILED':>7s}")
    for phase in (*PHASES, "none"):
        row = [tally[(phase, v)] for v in ("confirmed", "watchdog", "FAILED")]
        if any(row):
            print(f"{phase:10s} {row[0]:9d} {row[1]:9d} {row[2]:7d}")
    total = {v: sum(n for (_, w), n in tally.items() if w == v) for v in ("confirmed", "watchdog", "FAILED")}
    print(f"{'all':10s} {total['confirmed']:9d} {total['watchdog']:9d} {total['FAILED']:7d}"
          f"   ({time.monotonic() - started:.0f} s)")
    for ending, err in failures:
        print("\nfailed:", ending, err, sep="\n")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
