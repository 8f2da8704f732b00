"""Analysis of recorded runs: metrics JSON, figures, and — for the paper's cases only — their targets.

What a run is comes from the run record inside its bag (``ehm.runrecord``: the scenario, its resolved
plant and controller parameters, the software version), or, for bags recorded before bags carried it,
from the ``scenario.yaml`` that ``scripts/run.py`` wrote beside the bag. Then:

- a **paper case** — the scenario is one of the seed's validation cases (:data:`PAPER_CASES`: Case 1
  ``case1_constrained``, Fig. 5.3; Case 2 ``case2_disturbance``, Fig. 5.4; the working arm
  ``arm_square``, Figs. 5.5/5.6) and has that case's structure — gets the seed's figures and the
  issue's targets. A target that needs more than the run holds (the motion to have come to rest, the
  run to reach 1 s after the force step, both variants) is reported ``N/A`` with the reason, never as
  a failure;
- **any other run** (another scenario, runs of different scenarios together, or a bag without any
  scenario) is analysed generically — metrics, an overview and an actuation figure per run — and the
  result says why no paper target applies.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ehm.analysis import plots
from ehm.analysis.bagdata import find_bag, load_run
from ehm.analysis.metrics import actuation_metrics, disturbance_metrics, parameter_metrics, run_metrics
from ehm.analysis.truth import true_theta_of_record
from ehm.rundata import RunData
from ehm.runrecord import load_record

MM = 1e3
#: The seed's validation cases: scenario name -> case kind.
PAPER_CASES = {"case1_constrained": "constrained", "case2_disturbance": "disturbance", "arm_square": "arm"}
GENERIC = "generic"
#: The desired motion counts as complete when x_d has not moved over this final interval [s].
REST_INTERVAL = 0.5
#: Window after a force step for the peak and the recovery [s] (metrics.disturbance_metrics).
STEP_WINDOW = 1.0
PASS, FAIL, NA = "PASS", "FAIL", "N/A"


@dataclass
class Run:
    """One analysed run: its label (run directory name), bag, time series, run record and metrics."""

    label: str
    bag: Path
    rd: RunData
    record: Optional[dict]
    source: str
    metrics: dict

    @property
    def scenario(self) -> dict:
        return (self.record or {}).get("scenario") or {}


def run_label(path: Path) -> str:
    bag = find_bag(path)
    run_dir = bag.parent if bag.name == "bag" else bag
    return run_dir.name


def default_out(paths: Sequence[str | Path]) -> Path:
    """Where the analysis of ``paths`` goes by default: ``<run>/analysis`` for one run directory,
    ``<parent>/analysis`` for several runs, ``<bag>_analysis`` beside a bare bag directory (never
    inside a bag)."""
    bag = find_bag(paths[0])
    run_dir = bag.parent if bag.name == "bag" else None
    if len(paths) > 1:
        return (run_dir or bag).parent / "analysis"
    return run_dir / "analysis" if run_dir is not None else bag.parent / f"{bag.name}_analysis"


def run_scenario(path: Path) -> dict:
    """The scenario mapping of a run: from its bag's run record, else from a scenario.yaml beside it."""
    rec, _ = load_record(find_bag(path))
    return (rec or {}).get("scenario") or {}


def force_step(sc: dict) -> Optional[tuple[float, float]]:
    """(time, amplitude) of the first step component of the scenario's force profile, if any."""
    for c in (sc.get("plant", {}) or {}).get("force_profile", []) or []:
        if c.get("kind") == "step":
            return float(c.get("start_time", 0.0)), float(c["amplitude"])
    return None


def case_of(sc: dict) -> str:
    """The paper case a scenario mapping is (``constrained``, ``disturbance``, ``arm``), else ``generic``."""
    return classify_scenarios([sc])[0]


def classify_scenarios(scenarios: Sequence[dict]) -> tuple[str, str]:
    """``(case, note)``: the paper case all ``scenarios`` are, or ``generic`` with the reason."""
    if not scenarios or any(not sc for sc in scenarios):
        return GENERIC, ("no scenario: the bag has no run record and no scenario.yaml lies beside it, so the run "
                         "is analysed generically and the paper's targets do not apply")
    names = {str(sc.get("name", "")) for sc in scenarios}
    if len(names) != 1:
        return GENERIC, f"runs of different scenarios {sorted(names)}: analysed generically, no paper targets"
    name = names.pop()
    case = PAPER_CASES.get(name)
    if case is None:
        return GENERIC, (f"scenario '{name}' is not one of the paper's cases ({', '.join(PAPER_CASES)}): analysed "
                         "generically, the paper's targets do not apply")
    kinds = {(sc.get("plant") or {}).get("kind", "cylinder") for sc in scenarios}
    want = "arm" if case == "arm" else "cylinder"
    if kinds != {want}:
        return GENERIC, f"scenario '{name}' runs a {sorted(kinds)} plant, the paper's case a {want}: analysed generically"
    if case == "disturbance" and any(force_step(sc) is None for sc in scenarios):
        return GENERIC, f"scenario '{name}' has no force step, which Case 2 is about: analysed generically"
    return case, ""


def _fmt(v, scale=1.0, digits=3) -> str:
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * scale:.{digits}g}"


def motion_complete(rd: RunData, interval: float = REST_INTERVAL) -> bool:
    """True if the desired positions x_d have not moved over the run's last ``interval`` [s]."""
    if rd.t_cmd.size < 2 or rd.t_cmd[-1] - rd.t_cmd[0] < interval:
        return False
    tail = rd.xd[rd.t_cmd >= rd.t_cmd[-1] - interval]
    return bool(np.all(np.abs(tail - tail[-1]) <= 1e-12))


def targets(case: str, runs: Sequence[Run]) -> list[dict]:
    """The issue's targets of a paper case, evaluated on the measured metrics (empty for ``generic``).
    Each entry: target, value, limit, unit, status (PASS / FAIL / N/A), pass (status == PASS), note."""
    out = []

    def add(name, value, limit, ok, unit="", note="", applies=True, why=""):
        status = (PASS if ok else FAIL) if applies else NA
        out.append({"target": name, "value": value if applies else None, "limit": limit, "unit": unit,
                    "status": status, "pass": status == PASS, "note": note if applies else why})

    if case == "constrained":
        for r in runs:
            rd, m = r.rd, r.metrics
            c = m["cylinders"][rd.names[0]]
            done = motion_complete(rd)
            why = (f"the run ends at {rd.t[-1]:.2f} s while x_d is still moving: the target needs the whole "
                   "motion")
            add(f"{r.label}: max |xp_dot| <= v_max", c["max_xp_dot"], c["v_max_bound"],
                c["max_xp_dot"] <= c["v_max_bound"] * (1 + 1e-12), "m/s")
            add(f"{r.label}: x_d peak velocity (exact)", c["max_xd_dot_exact"], 0.23,
                abs(c["max_xd_dot_exact"] - 0.23) < 1e-3, "m/s", applies=done, why=why)
            add(f"{r.label}: x_p reaches x_d (final |x_p - x_d|)", c["final_abs_xp_minus_xd"], 1e-6,
                c["final_abs_xp_minus_xd"] <= 1e-6, "m", applies=done, why=why)
            add(f"{r.label}: RMS(x - x_p)", c["rms_x_minus_xp"] * MM, 0.2, c["rms_x_minus_xp"] <= 2e-4, "mm")
            add(f"{r.label}: planner bound violations", m["bound_violations"], 0, m["bound_violations"] == 0)
    elif case == "disturbance":
        # runs against different plants (the rig as built, the exact-model reference) are judged apart
        groups: dict[str, list] = {}
        for r in runs:
            groups.setdefault(str((r.scenario.get("plant") or {}).get("machine", "")), []).append(r)
        for machine, grp in groups.items():
            tag = "" if len(groups) == 1 else f" [{Path(machine).stem}]"
            by = {r.rd.controller: r for r in grp}
            st = force_step(grp[0].scenario)
            t_need = st[0] + STEP_WINDOW
            long_enough = all(r.rd.t[-1] > t_need for r in grp)
            why = f"the run ends before t_step + {STEP_WINDOW:g} s = {t_need:g} s"
            if "arc" in by:
                r = by["arc"]
                d = r.metrics.get("disturbance", {})
                add(f"{r.label}: recovery to 10 % of peak", d.get("recovery_time_10pct"), 0.5,
                    d.get("recovery_time_10pct", math.inf) <= 0.5, "s", applies=long_enough, why=why)
                has = "load_estimate_error_at_3s_pct" in d
                add(f"{r.label}: load-estimate change at 3 s vs step", d.get("load_estimate_error_at_3s_pct"), 5.0,
                    d.get("load_estimate_error_at_3s_pct", math.inf) <= 5.0, "%",
                    applies=long_enough and r.rd.t[-1] >= 3.0 and has,
                    why=why if not (long_enough and r.rd.t[-1] >= 3.0) else "the run recorded no load estimate")
            if "arc" in by and "drc" in by:
                r1 = by["arc"].metrics.get("disturbance", {}).get("residual_rms", math.nan)
                r2 = by["drc"].metrics.get("disturbance", {}).get("residual_rms", math.nan)
                ratio = r2 / r1 if r1 > 0 else math.inf
                add(f"C2 residual RMS / C1 residual RMS{tag}", ratio, 5.0, ratio >= 5.0, applies=long_enough, why=why)
            else:
                add(f"C2 residual RMS / C1 residual RMS{tag}", None, 5.0, False, applies=False,
                    why="needs both an ARC (C1) and a DRC (C2) run of the case")
    elif case == "arm":
        by = {r.rd.controller: r for r in runs}
        if "lightweight" in by:
            r = by["lightweight"]
            for name, c in r.metrics["cylinders"].items():
                add(f"{r.label}: RMS(x - x_p) {name}", c["rms_x_minus_xp"] * MM, 1.0, c["rms_x_minus_xp"] <= 1e-3, "mm")
        if "lightweight" in by and "open_loop" in by:
            r1, r3 = by["lightweight"], by["open_loop"]
            done = motion_complete(r1.rd) and motion_complete(r3.rd)
            why = "the runs end before the task path has come to rest: the target compares errors after the cycle"
            for name in r1.metrics["cylinders"]:
                c1, c3 = r1.metrics["cylinders"][name], r3.metrics["cylinders"][name]
                grows = c3["rms_x_minus_xp_last_quarter"] > c3["rms_x_minus_xp_first_quarter"]
                add(f"C3 error grows over the cycle ({name}: last/first quarter RMS)",
                    c3["rms_x_minus_xp_last_quarter"] / max(c3["rms_x_minus_xp_first_quarter"], 1e-12), 1.0,
                    grows, applies=done, why=why)
                ratio = c3["final_abs_x_minus_xp"] / max(c1["final_abs_x_minus_xp"], 1e-12)
                add(f"C3/C1 final error ({name})", ratio, 10.0, ratio >= 10.0, applies=done, why=why,
                    note=f"C3 {_fmt(c3['final_abs_x_minus_xp'], MM)} mm, C1 {_fmt(c1['final_abs_x_minus_xp'], MM)} mm "
                         f"(its rod speed at the end {_fmt(c1['final_abs_velocity'], MM)} mm/s)")
    return out


def command_limits(record: Optional[dict], names: Sequence[str]) -> Optional[np.ndarray]:
    """The controller's command limit per cylinder from a run record's resolved controller parameters
    (``command_limit`` of spool controllers, each cylinder's ``flow_limit`` of flow controllers)."""
    params = ((record or {}).get("resolved") or {}).get("controller") or {}
    cyl = params.get("cylinders") or {}
    out = []
    for name in names:
        c = cyl.get(name) or {}
        lim = c.get("command_limit", c.get("flow_limit", params.get("command_limit")))
        out.append(float(lim) if isinstance(lim, (int, float)) else math.nan)
    return np.array(out) if np.any(np.isfinite(out)) else None


def load(path: str | Path) -> Run:
    """Read one run (bag or run directory): time series, run record, metrics."""
    bag = find_bag(path)
    rd = load_run(bag)
    record, source = load_record(bag)
    m = run_metrics(rd)
    m["actuation"] = actuation_metrics(rd)
    sc = (record or {}).get("scenario") or {}
    st = force_step(sc)
    if st is not None:
        m["disturbance"] = disturbance_metrics(rd, st[0], st[1], STEP_WINDOW)
    theta = true_theta_of_record(record, rd.t_ctrl) if rd.parameter_names else None
    if theta is not None:
        m["parameters"] = parameter_metrics(rd, theta)
    m["scenario_source"] = source
    return Run(run_label(Path(path)), bag, rd, record, source, m)


def _provenance(r: Run) -> dict:
    rec = r.record or {}
    sw = rec.get("software") or {}
    return {"source": r.source, "run": rec.get("run"), "scenario": r.scenario.get("name"),
            "ehm": sw.get("ehm"), "git_commit": sw.get("git_commit"), "git_dirty": sw.get("git_dirty"),
            "recorded_at": rec.get("recorded_at")}


def analyze(paths: Sequence[str | Path], out: Optional[str | Path] = None,
            formats: Sequence[str] = plots.DEFAULT_FORMATS) -> dict:
    """Analyse one or more runs; write metrics.json and the figures into ``out`` (default
    ``<run>/analysis``, or ``<parent>/analysis`` for several runs). Returns the result mapping."""
    formats = plots.check_formats(formats)
    runs = [load(p) for p in paths]
    case, note = classify_scenarios([r.scenario for r in runs])
    out = Path(out) if out is not None else default_out(paths)
    out.mkdir(parents=True, exist_ok=True)
    figs: list[Path] = []
    pairs = [(r.label, r.rd) for r in runs]
    if case == "constrained":
        for r in runs:
            figs += plots.fig_constrained(r.rd, out / f"fig5_3_constrained_{r.label}", formats)
    elif case == "disturbance":
        st = force_step(runs[0].scenario)
        first = runs[0]
        theta = true_theta_of_record(first.record, first.rd.t_ctrl)
        true_load = (first.rd.t_ctrl, theta[:, 3] / theta[:, 0]) if theta is not None else None
        figs += plots.fig_disturbance(pairs, out / "fig5_4_disturbance", st[0] if st else None, true_load, formats)
        if any(r.rd.parameter_names for r in runs):
            figs += plots.fig_parameters(pairs, out / "fig5_4_parameters",
                                         (first.rd.t_ctrl, theta) if theta is not None else None,
                                         st[0] if st else None, formats)
    elif case == "arm":
        figs += plots.fig_arm_cylinders(pairs, out / "fig5_5_arm_cylinders", formats)
        figs += plots.fig_tool_path(pairs, out / "fig5_6_tool_path", formats)
    else:
        for r in runs:
            figs += plots.fig_overview(r.rd, out / f"overview_{r.label}", formats,
                                       title=f"{r.label}: {r.scenario.get('name', 'no scenario')} ({r.rd.controller})")
            if "tool_path" in r.metrics:
                figs += plots.fig_tool_path([(r.label, r.rd)], out / f"tool_path_{r.label}", formats,
                                            title=f"{r.label}: tool-point path; arrows: direction of travel")
            if r.rd.parameter_names:
                theta = true_theta_of_record(r.record, r.rd.t_ctrl)
                figs += plots.fig_parameters([(r.label, r.rd)], out / f"parameters_{r.label}",
                                             (r.rd.t_ctrl, theta) if theta is not None else None, formats=formats)
    for r in runs:
        figs += plots.fig_actuation(r.rd, out / f"actuation_{r.label}", command_limits(r.record, r.rd.names), formats,
                                    title=f"{r.label}: actuation ({r.rd.controller})")
    result = {"case": case, "paper_case": case != GENERIC, "note": note,
              "scenario": runs[0].scenario.get("name") if case != GENERIC else None,
              "provenance": {r.label: _provenance(r) for r in runs},
              "runs": {r.label: r.metrics for r in runs},
              "targets": targets(case, runs), "figures": [str(f) for f in figs]}
    (out / "metrics.json").write_text(json.dumps(result, indent=2, default=float))
    return result


def _source_line(result: dict) -> str:
    parts = []
    for label, p in result.get("provenance", {}).items():
        if p["source"] == "bag":
            parts.append(f"{label}: scenario '{p['scenario']}' from the bag's run record (ehm {p['ehm']}, commit "
                         f"{(p['git_commit'] or 'unknown')[:12]}{' with local changes' if p['git_dirty'] else ''}, "
                         f"recorded {p['recorded_at']})")
        elif p["source"] == "scenario.yaml":
            parts.append(f"{label}: scenario '{p['scenario']}' from the scenario.yaml beside the bag (an older bag "
                         "without a run record)")
        else:
            parts.append(f"{label}: no scenario")
    return "; ".join(parts)


def summary_lines(result: dict) -> list[str]:
    """Human-readable table lines of a result of :func:`analyze`."""
    lines = [f"case: {result['case']}" + (f" (scenario {result['scenario']})" if result.get("scenario") else "")]
    if result.get("note"):
        lines.append(f"  note: {result['note']}")
    lines.append(f"  source: {_source_line(result)}")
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
        lines.append(_target_line(t, bold=False))
    if not result["targets"]:
        lines.append("  targets: none (not a paper case)")
    return lines


def _target_line(t: dict, bold: bool) -> str:
    tag = f"**{t['status']}**" if bold else f"[{t['status']}]"
    head = f"- {tag}" if bold else f"  {tag}"
    if t["status"] == NA:
        return f"{head} {t['target']} (target {t['limit']} {t['unit']}): not applicable — {t['note']}"
    return (f"{head} {t['target']}: {_fmt(t['value'])} {t['unit']} (target {t['limit']} {t['unit']})"
            + (f"; {t['note']}" if t.get("note") else ""))


def write_markdown(results: dict[str, dict], path: str | Path, title: str = "ehm report") -> Path:
    """A markdown report: per group of runs the provenance, metrics table, targets (PASS/FAIL/N/A with
    numbers, paper cases only) and figures (PNG)."""
    path = Path(path)
    lines = [f"# {title}", "",
             "Generated from the recorded bags by `scripts/report.py`; every number below is measured on those "
             "bags, and what each run was is read from the run record inside its bag.", ""]
    for group, res in results.items():
        lines += [f"## {group} ({res['case']})", "", f"Source: {_source_line(res)}.", ""]
        if res.get("note"):
            lines += [f"Note: {res['note']}.", ""]
        lines += ["| run | cylinder | RMS x−x_p [mm] | max x−x_p [mm] | RMS x_p−x_d [mm] | max ẋ_p [m/s] | bound [m/s] |"
                  " saturated [%] |", "|---|---|---|---|---|---|---|---|"]
        for label, m in res["runs"].items():
            for name, c in m["cylinders"].items():
                sat = (m.get("actuation", {}).get(name, {}) or {}).get("saturated_fraction")
                lines.append(f"| {label} ({m['controller']}) | {name} | {_fmt(c['rms_x_minus_xp'], MM)} | "
                             f"{_fmt(c['max_x_minus_xp'], MM)} | {_fmt(c['rms_xp_minus_xd'], MM)} | "
                             f"{_fmt(c['max_xp_dot'])} | {_fmt(c['v_max_bound'])} | "
                             f"{_fmt(sat, 100.0) if sat is not None else '–'} |")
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
            p = m.get("parameters")
            if p:
                extra.append(f"- {label}: θ̂ at the end against the plant's true θ: " + ", ".join(
                    f"{k} {_fmt(v['final_estimate'])} vs {_fmt(v['final_true'])}" for k, v in p.items()))
        lines += [""] + extra + [""]
        if res["targets"]:
            lines += ["Targets:", ""] + [_target_line(t, bold=True) for t in res["targets"]]
            if any(t["status"] == FAIL for t in res["targets"]):
                lines += ["", "A missed target is explained, with its numbers, in the README "
                          "(\"What the main job shows\")."]
        else:
            lines.append("Targets: none (not a paper case).")
        lines.append("")
        for f in res["figures"]:
            if not f.endswith(".png"):
                continue
            rel = Path(f).resolve().relative_to(path.parent.resolve()) if Path(f).resolve().is_relative_to(
                path.parent.resolve()) else Path(f)
            lines.append(f"![{Path(f).stem}]({rel})")
        lines.append("")
    path.write_text("\n".join(lines))
    return path
