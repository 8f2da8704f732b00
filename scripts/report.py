#!/usr/bin/env python3
"""Analyse the bags of the paper cases (as written by scripts/demo.sh) and write bags/report.md:
scripts/report.py [case1] [case2] [arm]"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ehm.analysis.report import analyze, summary_lines, write_markdown  # noqa: E402

CASES = {"case1": ("case1_constrained", None), "case2": ("case2_disturbance", ["C1", "C2"]),
         "arm": ("arm_square", ["C1", "C3"])}


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or list(CASES)
    results = {}
    for c in names:
        if c not in CASES:
            print(f"[report] unknown case {c!r}; use {list(CASES)}", file=sys.stderr)
            return 2
        scen, variants = CASES[c]
        base = ROOT / "bags" / scen
        paths = [base] if variants is None else [base / v for v in variants]
        missing = [p for p in paths if not p.exists()]
        if missing:
            print(f"[report] no bag for {c} at {missing[0]} (run scripts/run.py config/scenarios/{scen}.yaml)",
                  file=sys.stderr)
            return 2
        res = analyze(paths, base / "analysis")
        results[scen] = res
        print("\n".join(summary_lines(res)))
    out = write_markdown(results, ROOT / "bags" / "report.md")
    print(f"[report] {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
