#!/usr/bin/env python3
"""Analyse groups of recorded runs and write one markdown report with their metrics, targets and figures.

Each INPUT is one group, analysed as by scripts/analyze.py:
  - a run or bag directory (one run), e.g. bags/case1_constrained, or
  - a directory whose sub-directories are runs (the variants of a scenario, as scripts/run.py writes
    them: <out>/<variant>/bag), e.g. bags/case2_disturbance (C1 and C2).

What each run is comes from the run record inside its bag (scenario, resolved parameters, software
version); older bags fall back to the scenario.yaml beside them. The paper's cases get the seed's figures
and targets; other runs are analysed generically and the report says why no target applies.

The figures and metrics.json of a group go to <group>/analysis/; the report to --out (default: report.md
in the inputs' common parent directory). Exit codes: 0 done, 1 with --strict if a target FAILs, 2 bad
input.

Examples:
  scripts/report.py bags/case1_constrained bags/case2_disturbance bags/arm_square   # -> bags/report.md
  scripts/report.py bags/mine --out /tmp/mine.md --title "my runs" --formats png pdf
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def group_runs(path: Path) -> list[Path]:
    """The runs of one input: itself if it is a run/bag directory, else its sub-directories that are."""
    from ehm.analysis.bagdata import find_bag

    try:
        find_bag(path)
        return [path]
    except FileNotFoundError:
        pass
    runs = []
    for d in sorted(p for p in path.iterdir() if p.is_dir()) if path.is_dir() else []:
        try:
            find_bag(d)
            runs.append(d)
        except FileNotFoundError:
            continue
    return runs


def main(argv=None) -> int:
    from ehm.analysis.plots import DEFAULT_FORMATS, FORMATS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="+", metavar="INPUT", help="run/bag directories or directories of variants")
    ap.add_argument("--out", metavar="FILE", help="markdown report (default: <common parent>/report.md)")
    ap.add_argument("--title", default="ehm report", help="report title")
    ap.add_argument("--formats", nargs="+", default=list(DEFAULT_FORMATS), choices=FORMATS,
                    help=f"figure formats (default: {' '.join(DEFAULT_FORMATS)}; the report links the PNGs)")
    ap.add_argument("--strict", action="store_true", help="exit 1 if a paper-case target FAILs")
    a = ap.parse_args(argv)
    from ehm.analysis.report import FAIL, analyze, summary_lines, write_markdown

    inputs = [Path(p) for p in a.inputs]
    results = {}
    for p in inputs:
        runs = group_runs(p)
        if not runs:
            print(f"[report] error: no bag in {p} (a rosbag2 directory, a run directory holding bag/, or a "
                  "directory of such runs)", file=sys.stderr)
            return 2
        name = p.resolve().name
        if name in results:
            name = str(p)
        try:
            res = analyze(runs, p / "analysis" if len(runs) > 1 else None, a.formats)
        except (FileNotFoundError, ValueError) as exc:
            print(f"[report] error: {p}: {exc}", file=sys.stderr)
            return 2
        results[name] = res
        print(f"== {name}")
        print("\n".join(summary_lines(res)))
    out = Path(a.out) if a.out else Path(os.path.commonpath([str(p.resolve().parent) for p in inputs])) / "report.md"
    write_markdown(results, out, a.title)
    print(f"[report] {out}")
    if a.strict and any(t["status"] == FAIL for r in results.values() for t in r["targets"]):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
