#!/usr/bin/env python3
"""Hold-pose stability map of the working arm: scripts/stability_map.py [--scenario S] [--per-axis 5]
[--payload KG] [--workers 2] [--out bags/stability].

Runs the arm scenario's plant and controller (default config/scenarios/arm_square.yaml, variant C1: the
lightweight controller) at per_axis³ hold poses spanning the cylinders' strokes — the whole reachable
workspace — each with a 10 mm move and a hold, measures the oscillation amplitude after 3 s
(ehm.sim.stability), prints the summary and writes OUT/stability_map.png (tool positions coloured by the
amplitude) and OUT/stability_map.json. Exit 0 if every pose is stable (amplitude < 0.1 mm), 1 if not,
2 on a usage/config error.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.config import ConfigError  # noqa: E402
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping  # noqa: E402
from ehm.sim.stability import amplitude_ok, stability_map, summary_lines  # noqa: E402


def plot(results, path: Path, limit: float, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.array([r.pose[0] for r in results])
    z = np.array([r.pose[1] for r in results])
    a = np.array([r.amplitude_max for r in results]) * 1e3
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    sc = axes[0].scatter(x, z, c=a, cmap="viridis", vmin=0.0, vmax=max(limit * 1e3, a.max()), s=40,
                         edgecolors=["r" if not r.stable else "k" for r in results])
    fig.colorbar(sc, ax=axes[0], label="oscillation amplitude after 3 s [mm]")
    axes[0].set_xlabel("tool x [m]")
    axes[0].set_ylabel("tool z [m]")
    axes[0].set_title(f"{sum(r.stable for r in results)}/{len(results)} hold poses stable (< {limit * 1e3:g} mm)")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[1].semilogy(sorted(np.maximum(a, 1e-9)), ".-")
    axes[1].axhline(limit * 1e3, color="r", ls="--", label="limit")
    axes[1].set_xlabel("pose (sorted)")
    axes[1].set_ylabel("amplitude [mm]")
    axes[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="config/scenarios/arm_square.yaml", help="arm scenario file")
    ap.add_argument("--variant", default="C1", help="variant of the scenario (default C1)")
    ap.add_argument("--per-axis", type=int, default=5, help="grid points per cylinder stroke (default 5: 125 poses)")
    ap.add_argument("--payload", type=float, default=None, help="payload mass [kg] (default: the machine file's)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", default="bags/stability", help="output directory (default bags/stability)")
    a = ap.parse_args(argv)
    limit = 1.0e-4
    try:
        runs = expand_variants(load_scenario_mapping(a.scenario))
        if a.variant not in runs:
            raise ConfigError("variant", f"{a.variant!r} not in {sorted(runs)}")
        m = runs[a.variant]
        if a.payload is not None:
            from ehm.sim.sweep import arm_machine_file

            m = deep_merge(m, {"plant": {"machine": arm_machine_file(a.payload, m["plant"]["machine"])}})
        results = stability_map(m, per_axis=a.per_axis, workers=a.workers, amplitude_limit=limit)
    except (ConfigError, ValueError) as exc:
        print(f"[stability_map] error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print("\n".join(summary_lines(results, limit)))
    title = f"{a.scenario} {a.variant}, controller {m['controller']['kind']}" + (
        f", payload {a.payload:g} kg" if a.payload is not None else "")
    plot(results, out / "stability_map.png", limit, title)
    (out / "stability_map.json").write_text(json.dumps([dataclasses.asdict(r) for r in results], indent=1))
    print(f"[stability_map] wrote {out / 'stability_map.png'} and {out / 'stability_map.json'}")
    return 0 if amplitude_ok(results) else 1


if __name__ == "__main__":
    sys.exit(main())
