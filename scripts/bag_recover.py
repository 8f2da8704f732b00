#!/usr/bin/env python3
"""Salvage a truncated bag (e.g. a recorder killed with SIGKILL) into a readable one:
scripts/bag_recover.py <damaged bag dir or .mcap> <new bag dir>

Every complete message up to the tear is kept (the recorder writes 16 KiB chunks, so at most the last
chunk is lost), with each channel's offered QoS profiles and type hash; so are the run record
attachment (ehm/run_record.yaml), the metadata records and metadata.yaml's custom_data, so the recovered
bag is still analysed as the run it was. Prints messages recovered per topic; exit code 0 if anything
was recovered, 1 if nothing, 2 for a missing source or an existing destination.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    a = ap.parse_args(argv)
    from ehm.bag import recover

    src, dst = Path(a.src), Path(a.dst)
    if (src / "bag").is_dir() and not any(src.glob("*.mcap")):
        src = src / "bag"
    try:
        counts = recover(src, dst)
    except (FileNotFoundError, FileExistsError) as exc:
        print(f"[bag_recover] error: {exc}", file=sys.stderr)
        return 2
    for topic, n in sorted(counts.items()):
        print(f"{topic:35s} {n:8d}")
    print(f"[bag_recover] {sum(counts.values())} messages written to {dst}")
    return 0 if counts else 1


if __name__ == "__main__":
    sys.exit(main())
