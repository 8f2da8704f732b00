#!/usr/bin/env python3
"""Analyse recorded runs: metrics, figures and, for the paper's cases, their targets.

A BAG is a rosbag2 directory (metadata.yaml + MCAP) or a run directory holding bag/ (as scripts/run.py
writes it). Several BAGs are analysed together as variants of one case (C1 vs C2, C1 vs C3).

What each run is (scenario, the plant's and controller's parameters, software version) is read from the
run record inside its bag; bags recorded before bags carried one fall back to the scenario.yaml beside
them. The paper's cases (case1_constrained, case2_disturbance, arm_square) get the seed's figures
(5.3; 5.4 with the parameter estimates against the plant's true values; 5.5; 5.6) and the targets
(PASS / FAIL, or N/A with the reason when the run is too short for a target). Any other bag — another
scenario, or none at all — is analysed generically (overview figure, no targets) and says so. Every run
also gets an actuation figure (valve commands and saturation, head/rod pressures, pump flow and LS
pressure where recorded).

Writes metrics.json and the figures (PNG and SVG by default) into DIR (default: <run>/analysis, or
<parent>/analysis for several runs) and prints the metrics and the targets.

Exit codes: 0 done (targets are reported, not enforced), 1 with --strict if a target FAILs,
2 bad input (no bag, unreadable bag, unknown format).

Examples:
  scripts/analyze.py bags/case1_constrained
  scripts/analyze.py bags/case2_disturbance/C1 bags/case2_disturbance/C2 --formats png pdf
  scripts/analyze.py /some/copied/bag --out /tmp/ana
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def main(argv=None) -> int:
    from ehm.analysis.plots import DEFAULT_FORMATS, FORMATS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", metavar="BAG", help="bag or run directories (variants of one case)")
    ap.add_argument("--out", metavar="DIR", help="output directory for metrics.json and the figures")
    ap.add_argument("--formats", nargs="+", default=list(DEFAULT_FORMATS), choices=FORMATS,
                    help=f"figure formats (default: {' '.join(DEFAULT_FORMATS)})")
    ap.add_argument("--strict", action="store_true", help="exit 1 if a paper-case target FAILs")
    a = ap.parse_args(argv)
    from ehm.analysis.report import FAIL, analyze, summary_lines

    try:
        result = analyze(a.bags, a.out, a.formats)
    except (FileNotFoundError, ValueError) as exc:
        print(f"[analyze] error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(summary_lines(result)))
    for f in result["figures"]:
        print(f"[analyze] figure: {f}")
    if a.strict and any(t["status"] == FAIL for t in result["targets"]):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
