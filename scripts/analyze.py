#!/usr/bin/env python3
"""Analyse recorded runs: scripts/analyze.py <bag> [<bag2> ...] [--out DIR].

A <bag> is a rosbag2 directory or a run directory holding bag/ (as written by scripts/run.py). Writes
metrics.json and the seed's figures (5.3 constrained case, 5.4 disturbance C1 vs C2, 5.5/5.6 working arm)
into DIR (default: <run>/analysis, or <parent>/analysis for several runs), and prints the metrics table
and the paper-case targets. Exit code 0 (targets are reported, not enforced; --strict makes a failed
target exit 1).
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.analysis.report import analyze, summary_lines  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="bag or run directories")
    ap.add_argument("--out", help="output directory for metrics.json and PNGs")
    ap.add_argument("--strict", action="store_true", help="exit 1 if a paper-case target fails")
    a = ap.parse_args(argv)
    try:
        result = analyze(a.bags, a.out)
    except (FileNotFoundError, ValueError) as exc:
        print(f"[analyze] error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(summary_lines(result)))
    for f in result["figures"]:
        print(f"[analyze] figure: {f}")
    if a.strict and not all(t["pass"] for t in result["targets"]):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
