"""Analysis of one or two recorded runs: metrics JSON, the seed's figures, and the paper-case targets.

The kind of run is read from the ``scenario.yaml`` the run script stores next to each bag:
single cylinder with a force step → disturbance case (Fig. 5.4), single cylinder otherwise → constrained
case (Fig. 5.3), working arm → Figs. 5.5 and 5.6.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional, Sequence

import yaml

from ehm.analysis import plots
from ehm.analysis.bagdata import find_bag, load_run
from ehm.analysis.metrics import disturbance_metrics, run_metrics
from ehm.rundata import RunData

MM = 1e3


def run_label(path: Path) -> str:
    bag = find_bag(path)
    run_dir = bag.parent if bag.name == "bag" else bag
    return run_dir.name


def run_scenario(path: Path) -> dict:
    bag = find_bag(path)
    f = (bag.parent if bag.name == "bag" else bag) / "scenario.yaml"
    return yaml.safe_load(f.read_text()) if f.is_file() else {}


def force_step(sc: dict) -> Optional[tuple[float, float]]:
    """(time, amplitude) of the first step component of the scenario's force profile, if any."""
    for c in (sc.get("plant", {}) or {}).get("force_profile", []) or []:
        if c.get("kind") == "step":
            return float(c.get("start_time", 0.0)), float(c["amplitude"])
    return None


def case_of(sc: dict) -> str:
    kind = (sc.get("plant", {}) or {}).get("kind", "cylinder")
    if kind == "arm":
        return "arm"
    return "disturbance" if force_step(sc) else "constrained"


def _fmt(v, scale=1.0, digits=3) -> str:
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * scale:.{digits}g}"


def targets(case: str, labelled: Sequence[tuple[str, RunData, dict, dict]]) -> list[dict]:
    """The issue's targets for the paper cases, evaluated on the measured metrics."""
    out = []

    def add(name, value, limit, ok, unit="", note=""):
        out.append({"target": name, "value": value, "limit": limit, "unit": unit, "pass": bool(ok), "note": note})

    if case == "constrained":
        for label, rd, m, sc in labelled:
            c = m["cylinders"][rd.names[0]]
            add(f"{label}: max |xp_dot| <= v_max", c["max_xp_dot"], c["v_max_bound"],
                c["max_xp_dot"] <= c["v_max_bound"] * (1 + 1e-12), "m/s")
            add(f"{label}: x_d peak velocity (exact)", c["max_xd_dot_exact"], 0.23,
                abs(c["max_xd_dot_exact"] - 0.23) < 1e-3, "m/s")
            add(f"{label}: x_p reaches x_d (final |x_p - x_d|)", c["final_abs_xp_minus_xd"], 1e-6,
                c["final_abs_xp_minus_xd"] <= 1e-6, "m")
            add(f"{label}: RMS(x - x_p)", c["rms_x_minus_xp"] * MM, 0.2, c["rms_x_minus_xp"] <= 2e-4, "mm")
            add(f"{label}: planner bound violations", m["bound_violations"], 0, m["bound_violations"] == 0)
    elif case == "disturbance":
        by = {rd.controller: (label, rd, m) for label, rd, m, _ in labelled}
        if "arc" in by:
            label, rd, m = by["arc"]
            d = m["disturbance"]
            add(f"{label}: recovery to 10 % of peak", d.get("recovery_time_10pct"), 0.5,
                d.get("recovery_time_10pct", math.inf) <= 0.5, "s")
            if "load_estimate_error_at_3s_pct" in d:
                add(f"{label}: load-estimate change at 3 s vs step", d["load_estimate_error_at_3s_pct"], 5.0,
                    d["load_estimate_error_at_3s_pct"] <= 5.0, "%")
        if "arc" in by and "drc" in by:
            r1 = by["arc"][2]["disturbance"]["residual_rms"]
            r2 = by["drc"][2]["disturbance"]["residual_rms"]
            ratio = r2 / r1 if r1 > 0 else math.inf
            add("C2 residual RMS / C1 residual RMS", ratio, 5.0, ratio >= 5.0)
    elif case == "arm":
        by = {rd.controller: (label, rd, m) for label, rd, m, _ in labelled}
        if "lightweight" in by:
            label, rd, m = by["lightweight"]
            for name, c in m["cylinders"].items():
                add(f"{label}: RMS(x - x_p) {name}", c["rms_x_minus_xp"] * MM, 1.0, c["rms_x_minus_xp"] <= 1e-3, "mm")
        if "lightweight" in by and "open_loop" in by:
            m1, m3 = by["lightweight"][2], by["open_loop"][2]
            for name in m1["cylinders"]:
                c1, c3 = m1["cylinders"][name], m3["cylinders"][name]
                grows = c3["rms_x_minus_xp_last_quarter"] > c3["rms_x_minus_xp_first_quarter"]
                add(f"C3 error grows over the cycle ({name}: last/first quarter RMS)",
                    c3["rms_x_minus_xp_last_quarter"] / max(c3["rms_x_minus_xp_first_quarter"], 1e-12), 1.0,
                    grows)
                ratio = c3["final_abs_x_minus_xp"] / max(c1["final_abs_x_minus_xp"], 1e-12)
                add(f"C3/C1 final error ({name})", ratio, 10.0, ratio >= 10.0,
                    note=f"C3 {_fmt(c3['final_abs_x_minus_xp'], MM)} mm, C1 {_fmt(c1['final_abs_x_minus_xp'], MM)} mm "
                         f"(its rod speed at the end {_fmt(c1['final_abs_velocity'], MM)} mm/s)")
    return out


def analyze(paths: Sequence[str | Path], out: Optional[str | Path] = None) -> dict:
    """Analyse one or more runs of the same case; write metrics.json and PNGs into ``out``."""
    paths = [Path(p) for p in paths]
    runs = []
    for p in paths:
        rd = load_run(p)
        sc = run_scenario(p)
        m = run_metrics(rd)
        st = force_step(sc)
        if st is not None:
            m["disturbance"] = disturbance_metrics(rd, st[0], st[1])
        runs.append((run_label(p), rd, m, sc))
    case = case_of(runs[0][3])
    if out is None:
        b = find_bag(paths[0])
        run_dir = b.parent if b.name == "bag" else b
        out = run_dir.parent / "analysis" if len(paths) > 1 else run_dir / "analysis"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs = []
    pairs = [(label, rd) for label, rd, _, _ in runs]
    if case == "constrained":
        for label, rd, _, _ in runs:
            figs.append(plots.fig_constrained(rd, out / f"fig5_3_constrained_{label}.png"))
    elif case == "disturbance":
        st = force_step(runs[0][3])
        figs.append(plots.fig_disturbance(pairs, out / "fig5_4_disturbance.png", st[0] if st else None))
    else:
        figs.append(plots.fig_arm_cylinders(pairs, out / "fig5_5_arm_cylinders.png"))
        figs.append(plots.fig_tool_path(pairs, out / "fig5_6_tool_path.png"))
    result = {"case": case, "runs": {label: m for label, _, m, _ in runs},
              "targets": targets(case, runs), "figures": [str(f) for f in figs]}
    (out / "metrics.json").write_text(json.dumps(result, indent=2, default=float))
    return result


def summary_lines(result: dict) -> list[str]:
    """Human-readable table lines of a result of :func:`analyze`."""
    lines = [f"case: {result['case']}"]
    for label, m in result["runs"].items():
        for name, c in m["cylinders"].items():
            lines.append(f"  {label:>10} {name:>9}: RMS(x-x_p) {_fmt(c['rms_x_minus_xp'], MM)} mm, "
                         f"max {_fmt(c['max_x_minus_xp'], MM)} mm, max xp_dot {_fmt(c['max_xp_dot'])} "
                         f"(bound {_fmt(c['v_max_bound'])}) m/s, RMS(x_p-x_d) {_fmt(c['rms_xp_minus_xd'], MM)} mm")
        if "tool_path" in m:
            tp = m["tool_path"]
            lines.append(f"  {label:>10} tool path: RMS {_fmt(tp['rms'], MM)} mm, max {_fmt(tp['max'], MM)} mm")
        if "disturbance" in m and m["disturbance"]:
            d = m["disturbance"]
            lines.append(f"  {label:>10} disturbance: peak {_fmt(d['peak_error'], MM)} mm, recovery "
                         f"{_fmt(d['recovery_time_10pct'])} s, residual RMS {_fmt(d['residual_rms'], MM)} mm"
                         + (f", load-estimate change at 3 s {_fmt(d['load_estimate_change_at_3s'])} N"
                            if "load_estimate_change_at_3s" in d else ""))
        lines.append(f"  {label:>10} planner bound violations: {m['bound_violations']}")
    for t in result["targets"]:
        lines.append(f"  [{'PASS' if t['pass'] else 'FAIL'}] {t['target']}: {_fmt(t['value'])} {t['unit']} "
                     f"(target {t['limit']} {t['unit']})" + (f"; {t['note']}" if t.get("note") else ""))
    return lines


def write_markdown(results: dict[str, dict], path: str | Path, title: str = "ehm demo report") -> Path:
    """A markdown report: per case the metrics table, the targets (PASS/FAIL with numbers) and figures."""
    path = Path(path)
    lines = [f"# {title}", "",
             "Generated from the recorded bags by `scripts/analyze.py` logic; every number below is measured "
             "on the bags of this run.", ""]
    for case_name, res in results.items():
        lines += [f"## {case_name} ({res['case']})", "",
                  "| run | cylinder | RMS x−x_p [mm] | max x−x_p [mm] | RMS x_p−x_d [mm] | max ẋ_p [m/s] | bound [m/s] |",
                  "|---|---|---|---|---|---|---|"]
        for label, m in res["runs"].items():
            for name, c in m["cylinders"].items():
                lines.append(f"| {label} ({m['controller']}) | {name} | {_fmt(c['rms_x_minus_xp'], MM)} | "
                             f"{_fmt(c['max_x_minus_xp'], MM)} | {_fmt(c['rms_xp_minus_xd'], MM)} | "
                             f"{_fmt(c['max_xp_dot'])} | {_fmt(c['v_max_bound'])} |")
        extra = []
        for label, m in res["runs"].items():
            extra.append(f"- {label}: planner bound violations {m['bound_violations']}"
                         + (f"; tool path RMS {_fmt(m['tool_path']['rms'], MM)} mm, max "
                            f"{_fmt(m['tool_path']['max'], MM)} mm" if "tool_path" in m else "")
                         + (f"; tipping moment {_fmt(m['tipping_moment_min'])} … {_fmt(m['tipping_moment_max'])} N·m "
                            "(negative = stable)" if "tipping_moment_max" in m else ""))
            d = m.get("disturbance")
            if d:
                extra.append(f"- {label}: after the step: peak {_fmt(d['peak_error'], MM)} mm, recovery to 10 % "
                             f"{_fmt(d['recovery_time_10pct'])} s, residual RMS {_fmt(d['residual_rms'], MM)} mm"
                             + (f", load-estimate change by 3 s {_fmt(d['load_estimate_change_at_3s'])} N"
                                if "load_estimate_change_at_3s" in d else ""))
        lines += [""] + extra + ["", "Targets:", ""]
        for t in res["targets"]:
            lines.append(f"- **{'PASS' if t['pass'] else 'FAIL'}** {t['target']}: {_fmt(t['value'])} {t['unit']} "
                         f"(target {t['limit']} {t['unit']})" + (f"; {t['note']}" if t.get("note") else ""))
        if any(not t["pass"] for t in res["targets"]):
            lines += ["", "A missed target is explained, with its numbers, in the README "
                      "(\"What the main job shows\")."]
        lines.append("")
        for f in res["figures"]:
            rel = Path(f).resolve().relative_to(path.parent.resolve()) if Path(f).resolve().is_relative_to(
                path.parent.resolve()) else Path(f)
            lines.append(f"![{Path(f).stem}]({rel})")
        lines.append("")
    path.write_text("\n".join(lines))
    return path
