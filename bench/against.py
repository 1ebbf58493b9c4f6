"""A bench here and at another commit, alternately, in one command: the figure of each round and
their ratio, so a change is judged against its baseline on the same machine at the same time.

    python bench/against.py REF [--rounds 2] [--pattern REGEX] -- BENCH.py [ARGS…]

REF is checked out into a temporary git worktree and the bench run there with that tree first on
PYTHONPATH (this tree's installed dependencies serve both); a bench REF does not have is this tree's,
run on REF's code. ``--pattern`` picks the figure from
each run's output (default: bench/protocol.py's "wall 27.3 s").
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _timing import machine

ROOT = Path(__file__).resolve().parents[1]


def run(tree: Path, bench: list[str], pattern: re.Pattern[str]) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    script = tree / "bench" / bench[0]
    if not script.exists():   # a bench newer than REF: this tree's, on REF's code
        script = ROOT / "bench" / bench[0]
    out = subprocess.run([sys.executable, str(script), *bench[1:]], cwd=tree, env=env,
                         capture_output=True, text=True, check=False)
    found = pattern.search(out.stdout)
    if out.returncode != 0 or found is None:
        raise SystemExit(f"{tree}: {' '.join(bench)} failed or printed no figure:\n{out.stdout}\n{out.stderr}")
    return float(found.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ref", help="the commit to compare against (e.g. HEAD~1)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--pattern", default=r"wall ([0-9.]+) s", help="regex whose group 1 is the figure")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:cut])
    bench = argv[cut + 1:] or ["protocol.py"]   # after "--": the bench and its arguments
    pattern = re.compile(args.pattern)
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory(prefix="rig-daq-against-") as scratch:
        other = Path(scratch) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(other), args.ref], check=True,
                       capture_output=True)
        try:
            here, there = [], []
            for n in range(args.rounds):
                there.append(run(other, bench, pattern))
                here.append(run(ROOT, bench, pattern))
                print(f"round {n + 1}: {args.ref} {there[-1]:.2f}, this tree {here[-1]:.2f} "
                      f"({here[-1] / there[-1]:.3f}×)", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=False,
                           capture_output=True)
    print(f"median: {args.ref} {statistics.median(there):.2f}, this tree {statistics.median(here):.2f} → "
          f"{statistics.median(here) / statistics.median(there):.3f}× ({' '.join(bench)})")


if __name__ == "__main__":
    main()
