"""The one-parameter studies of the paper's Figure 7 a-c: P1 and P2 of the leading wheel against
one track or vehicle parameter, for several speeds (7d, the joint shape: :mod:`railjoint.batch.studies.joint`).

- ``pad-stiffness`` (7a): ``track.pad_stiffness`` 10-1000 MN/m, log-spaced;
- ``support-stiffness`` (7b): ``track.support_stiffness`` 10-1000 MN/m, log-spaced (two-layer
  track);
- ``wheelset-mass`` (7c): ``vehicle.wheelset_mass`` 200-1200 kg (the static load follows).

Each case simulates the leading wheel's joint passage only (:func:`passage_timing`).  The
findings compare the rows with the paper's qualitative statements by rules stated in
``summary.md``; the explanations quote numbers from :mod:`railjoint.formulas` (the equivalent track
of docs/formulas.md) and from the dip's geometry.
"""
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ... import formulas
from ...atomic import write_csv
from .common import (KMH, SPEEDS_KMH, Study, by_speed, check_scenario, contact_note,
                           count_text, csv_name, curvature_unloading, findings_md, header, kn,
                           middle_speed, ok_rows, pct, range_text, speed_cases, table, variant,
                           tidy)
from .plots import peaks_against
from .trends import half_rises, half_slopes, halves, linear_r2, slope, spread

#: Wheelset mass [kg] splitting the grid for "P1 levels off above 600-800 kg".
LEVEL_OFF_MASS = 700.0
#: "Flat": the stiff-half rise of P1 is at least this many times the soft-half change.
FLAT_FACTOR = 3.0
#: "Nearly flat": the spread (max - min)/min of P1 over the grid is below this.
NEARLY_FLAT = 0.10
#: "About linearly": R^2 of a straight-line fit of P2 against the mass at least this.
LINEAR_R2 = 0.98


@dataclass(frozen=True)
class Parameter:
    """The varied scenario key, and how to show it: ``scale`` from SI to ``unit``."""
    section: str
    key: str
    label: str
    unit: str
    scale: float
    log: bool

    @property
    def column(self) -> str:
        return f"{self.section}.{self.key}"

    def shown(self, value) -> str:
        return f"{value * self.scale:.4g}"


PAD = Parameter("track", "pad_stiffness", "rail pad stiffness", "MN/m", 1e-6, True)
SUPPORT = Parameter("track", "support_stiffness", "support stiffness", "MN/m", 1e-6, True)
MASS = Parameter("vehicle", "wheelset_mass", "wheelset (unsprung) mass per wheel", "kg", 1.0, False)


# --- cases -----------------------------------------------------------------------------------

def _value_cases(parameter: Parameter):
    def build(run):
        return speed_cases(run, [{parameter.section: {parameter.key: float(v)}}
                                 for v in run.options["values"]])
    return build


def _support_cases(run):
    check_scenario(run.base["track"]["layers"] == 2, "study support-stiffness varies "
                   "track.support_stiffness, which only the two-layer track has: leave "
                   "track.layers = 2")
    return _value_cases(SUPPORT)(run)


# --- reports -----------------------------------------------------------------------------------

def _curves(rows, x: Callable):
    """``{speed: (x values, P1 values, P2 values)}`` of the ok rows, sorted by x."""
    out = {}
    for speed, group in by_speed(ok_rows(rows)).items():
        group = sorted(group, key=x)
        out[speed] = ([x(r) for r in group], [r["P1_1"] for r in group], [r["P2_1"] for r in group])
    return out


def _results_table(rows, x: Callable, shown: Callable, label: str) -> str:
    """P1 / P2 [kN] of the leading wheel, one line per parameter value, one column per speed."""
    speeds = list(by_speed(rows))
    values = sorted({x(r) for r in rows})
    cells = {(x(r), speed): r for speed, group in by_speed(rows).items() for r in group}
    lines = []
    for v in values:
        line = [shown(v)]
        for speed in speeds:
            r = cells.get((v, speed))
            line.append("failed" if r is None or r["status"] != "ok"
                        else f"{kn(r['P1_1'])} / {kn(r['P2_1'])}")
        lines.append(line)
    return table([label] + [f"{s:g} km/h" for s in speeds], lines)


def _formula_at(run, parameter: Parameter, value, speed_kmh_value) -> dict:
    s = variant(run.base, {parameter.section: {parameter.key: float(value)},
                           "vehicle": {"speed": speed_kmh_value * KMH}})
    return formulas.formulas_for(s)


def _report(parameter: Parameter, findings: Callable, figure: str):
    """The report of a one-parameter study: CSV, the P1/P2 figure, summary.md."""
    def report(run, folder):
        x = lambda r: r[parameter.column]
        write_csv(folder / csv_name(run), *tidy(run.rows,
                  [("speed_kmh", lambda r: round(r["vehicle.speed"] / KMH, 6)), parameter.column]))
        label = f"{parameter.label} [{parameter.unit}]"
        peaks_against(folder / figure, ok_rows(run.rows), lambda r: x(r) * parameter.scale,
                      label, f"{run.study.title}", log=parameter.log)
        values = ", ".join(parameter.shown(v) for v in run.options["values"])
        speeds = ", ".join(f"{s:g}" for s in run.options["speeds"])
        trends, found = findings(run, _curves(run.rows, x))
        text = [header(run, f"{parameter.label} = {values} {parameter.unit}; speeds {speeds} km/h"),
                "## P1 / P2 of the leading wheel [kN]\n",
                _results_table(run.rows, x, lambda v: parameter.shown(v), label), "",
                contact_note(run.rows),
                "## Trends per speed\n", trends, "", findings_md(found),
                f"Figure: `{figure}` (P1 and P2 of the leading wheel against {parameter.label}, "
                f"one line per speed). Rows: `{csv_name(run)}`.\n"]
        (folder / "summary.md").write_text("\n".join(text))
    return report


def _pad_findings(run, curves):
    lines, p1_flags, p2_flags, p1_soft, p1_stiff, p2_soft, p2_stiff = [], [], [], [], [], [], []
    grid = None
    for speed, (x, p1, p2) in curves.items():
        s1, s2, grid = halves(x, p1)
        r1, r2 = half_rises(x, p2)
        q1, q2, _ = halves(x, p2)
        p1_flags.append(None if s1 is None else bool(s2 > 0 and FLAT_FACTOR * abs(s1) <= abs(s2)))
        p2_flags.append(None if r1 is None else bool(r1 > 0 and r2 < r1))
        p1_soft.append(s1), p1_stiff.append(s2), p2_soft.append(q1), p2_stiff.append(q2)
        lines.append([f"{speed:g}", pct(s1), pct(s2), pct(q1), pct(q2)])
    g = _grid_text(grid, PAD)
    trends = table(["speed [km/h]", f"P1 change {g[0]}", f"P1 change {g[1]}",
                    f"P2 change {g[0]}", f"P2 change {g[1]}"], lines)
    why1, why2 = _pad_why(run, grid)
    why1 += _stiff_half_p1(curves)
    found = [
        {"paper": "P1 is flat for soft pads, then rises for stiff pads",
         "ours": f"P1 changes by {range_text(p1_soft)} over {g[0]} and by "
                 f"{range_text(p1_stiff)} over {g[1]}; the stiff-half rise is at least "
                 f"{FLAT_FACTOR:g}x the soft-half change at {count_text(p1_flags)}",
         "agrees": (p1_flags), "why": why1},
        {"paper": "P2 rises fast, then slowly",
         "ours": f"P2 changes by {range_text(p2_soft)} over {g[0]} and by "
                 f"{range_text(p2_stiff)} over {g[1]}; it rises less over the stiff half at "
                 f"{count_text(p2_flags)}",
         "agrees": (p2_flags), "why": why2},
    ]
    return trends, found


def _grid_text(grid, parameter: Parameter):
    if grid is None:
        return ("the lower half", "the upper half")
    a, m, b = (parameter.shown(v) for v in grid)
    return (f"{a}-{m} {parameter.unit}", f"{m}-{b} {parameter.unit}")


def _stiff_half_p1(curves) -> str:
    """What the rows show of P1 over the stiff half of the grid at the middle speed."""
    if not curves:
        return ""
    speed = _middle_speed_of(curves)
    x, p1, _ = curves[speed]
    half = [(a, b) for a, b in zip(x, p1) if b is not None][len(x) // 2:]
    if len(half) < 2:
        return ""
    return (f" The rows at {speed:g} km/h, stiff half: P1 "
            + ", ".join(f"{kn(b)} kN at {PAD.shown(a)} MN/m" for a, b in half)
            + ". P1 is the first impact crest that stands out (docs/peaks.md): with the stiffest "
              "pads the first crest flattens into a shoulder of the rise and a later, larger "
              "crest is the first to stand out, so P1 can jump between grid points.")


def _pad_why(run, grid):
    if grid is None:
        return "too few points for a trend.", "too few points for a trend."
    speed = middle_speed(run)
    soft, mid, stiff = (_formula_at(run, PAD, v, speed) for v in grid)
    k_h = soft["hertz_stiffness"]
    why1 = (f"Jenkins' P1 treats the rail as a free effective mass m_e (docs/formulas.md), which "
            f"the pad only sets: m_e falls from {soft['effective_rail_mass']:.0f} to "
            f"{stiff['effective_rail_mass']:.0f} kg over the grid and Jenkins' P1 at {speed:g} km/h "
            f"goes from {kn(soft['jenkins_P1'])} to {kn(stiff['jenkins_P1'])} kN. In the "
            f"simulation a pad that approaches the Hertz contact stiffness K_H = "
            f"{k_h / 1e9:.2f} GN/m stiffens the rail's support at P1 frequencies, so P1 rises "
            f"once the pad passes a few hundred MN/m; soft pads leave the rail mass alone to "
            f"meet the wheel, whatever their stiffness.")
    why2 = (f"P2 follows the track stiffness: with pad and support in series the equivalent "
            f"k_t (docs/formulas.md) is {soft['track_stiffness'] / 1e6:.0f}, "
            f"{mid['track_stiffness'] / 1e6:.0f} and {stiff['track_stiffness'] / 1e6:.0f} MN/m "
            f"at the three grid points, bounded by the support once the pad is stiffer; Jenkins' "
            f"P2 at {speed:g} km/h: {kn(soft['jenkins_P2'])}, {kn(mid['jenkins_P2'])}, "
            f"{kn(stiff['jenkins_P2'])} kN.")
    return why1, why2


def _middle_speed_of(curves) -> float:
    speeds = sorted(curves)
    return speeds[len(speeds) // 2]


def _support_findings(run, curves):
    lines, p1_flags, p2_flags, spreads, convex = [], [], [], [], []
    grid = None
    for speed, (x, p1, p2) in curves.items():
        sp, (lower, upper) = spread(p1), half_slopes(x, p2)
        _, _, grid = halves(x, p2)
        rise = None if len(p2) < 2 or None in (p2[0], p2[-1]) else p2[-1] / p2[0] - 1.0
        p1_flags.append(None if sp is None else bool(sp < NEARLY_FLAT))
        flag = None if lower is None else bool(upper > lower and (rise or 0) > 0)
        p2_flags.append(flag)
        spreads.append(sp), convex.append(flag)
        lines.append([f"{speed:g}", pct(sp), pct(rise), _per100mn(lower), _per100mn(upper)])
    g = _grid_text(grid, SUPPORT)
    trends = table(["speed [km/h]", "P1 spread (max-min)/min", "P2 change over the grid",
                    f"P2 slope {g[0]} [kN per 100 MN/m]", f"P2 slope {g[1]} [kN per 100 MN/m]"],
                   lines)
    found = [
        {"paper": "P1 is nearly flat against the support stiffness",
         "ours": f"P1 spread over the grid {range_text(spreads)}; below "
                 f"{100 * NEARLY_FLAT:g} % at {count_text(p1_flags)}",
         "agrees": (p1_flags), "why": _support_why_p1(run, curves)},
        {"paper": "P2 grows more than linearly with the support stiffness",
         "ours": f"P2 rises over the grid, and (on linear axes) faster over {g[1]} than over "
                 f"{g[0]}, at {count_text(p2_flags)}",
         "agrees": (p2_flags), "why": _support_why_p2(run, curves, convex)},
    ]
    return trends, found


def _convex_speeds(curves, convex) -> str:
    speeds = [f"{v:g}" for v, c in zip(curves, convex) if c]
    if not speeds:
        return ""
    return (f" (at {', '.join(speeds)} km/h it rises faster over the stiff part because it "
            f"hardly rises, or falls, over the soft part)")


def _per100mn(value) -> str:
    """A slope [N per N/m] in kN per 100 MN/m."""
    return "n/a" if value is None else f"{value * 1e8 / 1e3:+.3f}"


def _support_why_p1(run, curves):
    if not curves:
        return "too few points for a trend."
    low, high = min(curves), max(curves)
    spreads = {v: spread(p1) for v, (_, p1, _) in curves.items()}
    lost = _lost_contact(run)
    at_high = sum(1 for r in lost if round(r["vehicle.speed"] / KMH, 6) == high)
    _, p1_high = curves[high][:2]
    falls = [p for p in p1_high if p is not None]
    falls = len(falls) >= 2 and falls[-1] < falls[0]
    text = (f"P1 lies at 500-1000 Hz, above the sleeper-on-support resonance (about 220 Hz for the "
            f"default track, docs/formulas.md), where the sleepers barely move: the wheel meets the "
            f"rail on its pads and the support hardly enters. Over the support grid P1 spreads by "
            f"{pct(spreads[low])} at {low:g} km/h and {pct(spreads[high])} at {high:g} km/h")
    if at_high:
        text += (f"; at {high:g} km/h the wheel leaves the rail in the dip in {at_high} of the "
                 f"{len(curves[high][0])} cases")
    if falls:
        text += ", and P1 there falls as the support stiffens"
    return text + ". This model's high-speed spread was not traced further."


def _support_why_p2(run, curves, convex):
    speed = _middle_speed_of(curves) if curves else None
    grid = halves(curves[speed][0], curves[speed][2])[2] if curves else None
    if grid is None:
        return "too few points for a trend."
    low, mid, high = (_formula_at(run, SUPPORT, v, speed) for v in grid)
    pad = run.base["track"]["pad_stiffness"]
    flatter = sum(1 for c in convex if c is False)
    x, _, p2 = curves[speed]
    steep = int(np.argmax(np.diff(p2) / np.diff(np.log10(x))))
    return (f"Pad ({pad / 1e6:.0f} MN/m) and support act in series at P2 frequencies, so the "
            f"equivalent track stiffness k_t (docs/formulas.md) grows only from "
            f"{low['track_stiffness'] / 1e6:.0f} to {mid['track_stiffness'] / 1e6:.0f} to "
            f"{high['track_stiffness'] / 1e6:.0f} MN/m at the three grid points while the support "
            f"stiffness grows {grid[2] / grid[0]:.0f}-fold (Jenkins' P2 at {speed:g} km/h: "
            f"{kn(low['jenkins_P2'])}, {kn(mid['jenkins_P2'])}, {kn(high['jenkins_P2'])} kN). On "
            f"linear axes P2 therefore rises more slowly over the stiff part of the grid than over "
            f"the soft part at {flatter} of {len(convex)} speeds{_convex_speeds(curves, convex)}; on "
            f"the log axis it is S-shaped, "
            f"steepest between {x[steep] / 1e6:.4g} and {x[steep + 1] / 1e6:.4g} MN/m at "
            f"{speed:g} km/h. Over a narrower range inside that band P2 can look convex; the "
            f"paper's range and pad stiffness are not those of this grid.")


def _mass_findings(run, curves):
    lines, p1_flags, p2_flags, below, above, r2s, p2_slopes = [], [], [], [], [], [], []
    for speed, (x, p1, p2) in curves.items():
        lo = [(m, p) for m, p in zip(x, p1) if m <= LEVEL_OFF_MASS]
        hi = [(m, p) for m, p in zip(x, p1) if m >= LEVEL_OFF_MASS]
        s_lo = slope(*zip(*lo)) if len(lo) >= 2 else None
        s_hi = slope(*zip(*hi)) if len(hi) >= 2 else None
        r2, s2 = linear_r2(x, p2), slope(x, p2)
        p1_flags.append(None if s_lo is None or s_hi is None
                        else bool(s_lo > 0 and s_hi < 0.5 * s_lo))
        p2_flags.append(None if r2 is None else bool(r2 >= LINEAR_R2 and s2 > 0))
        below.append(s_lo), above.append(s_hi), r2s.append(r2), p2_slopes.append(s2)
        lines.append([f"{speed:g}", _per100(s_lo), _per100(s_hi), _per100(s2),
                      "n/a" if r2 is None else f"{r2:.3f}"])
    m = f"{LEVEL_OFF_MASS:g} kg"
    trends = table(["speed [km/h]", f"P1 slope <= {m} [kN/100 kg]", f"P1 slope >= {m} [kN/100 kg]",
                    "P2 slope [kN/100 kg]", "P2 linear fit R^2"], lines)
    found = [
        {"paper": "P1 levels off above 600-800 kg",
         "ours": f"P1 slope up to {m}: {_slope_range(below)} kN/100 kg, from {m}: "
                 f"{_slope_range(above)} kN/100 kg; levels off (P1 rises up to {m}, and above it "
                 f"rises less than half as fast or falls) at {count_text(p1_flags)}",
         "agrees": (p1_flags), "why": _mass_why(run, "P1")},
        {"paper": "P2 grows about linearly with the wheelset mass",
         "ours": f"P2 slope {_slope_range(p2_slopes)} kN/100 kg, straight-line R^2 "
                 f"{_r2_range(r2s)}; R^2 >= {LINEAR_R2:g} at {count_text(p2_flags)}",
         "agrees": (p2_flags), "why": _mass_why(run, "P2")},
    ]
    return trends, found


def _per100(value) -> str:
    return "n/a" if value is None else f"{value * 100 / 1e3:+.1f}"


def _slope_range(values) -> str:
    v = [a for a in values if a is not None]
    return "n/a" if not v else f"{min(v) * 0.1:+.1f} to {max(v) * 0.1:+.1f}"


def _r2_range(values) -> str:
    v = [a for a in values if a is not None]
    return "n/a" if not v else f"{min(v):.3f} to {max(v):.3f}"


def _load_range(run) -> str:
    loads = [r["static_wheel_load"] for r in ok_rows(run.rows)]
    return "n/a" if not loads else f"{kn(min(loads))}-{kn(max(loads))}"


def _lost_contact(run) -> list:
    return [r for r in ok_rows(run.rows) if r["min_force"] is not None and r["min_force"] <= 0.0]


def _mass_why(run, peak: str) -> str:
    joint, masses = run.base["joint"], run.options["values"]
    v_max = max(run.options["speeds"]) * KMH
    heavy = curvature_unloading(max(masses), v_max, joint["depth"], joint["length"])
    light = curvature_unloading(min(masses), v_max, joint["depth"], joint["length"])
    lost = _lost_contact(run)
    at_kink = [r for r in lost if r.get("F_kink_1") is not None and r["F_kink_1"] <= 0.0]
    lost_text = (f"a wheel leaves the rail at some time (min force of either wheel 0) in {len(lost)} "
                 f"of {len(ok_rows(run.rows))} cases, and the leading wheel is in the air at the "
                 f"kink (no force just before it) in {len(at_kink)}"
                 + (f" (wheelset masses {min(r['vehicle.wheelset_mass'] for r in at_kink):g}-"
                    f"{max(r['vehicle.wheelset_mass'] for r in at_kink):g} kg, speeds "
                    f"{min(r['vehicle.speed'] for r in at_kink) / KMH:.0f}-"
                    f"{max(r['vehicle.speed'] for r in at_kink) / KMH:.0f} km/h)" if at_kink else ""))
    common = (f"Before the kink the wheel must follow the dip's curvature 8D/L^2, which unloads it "
              f"by m_u V^2 8D/L^2: {kn(light)} kN for {min(masses):g} kg and {kn(heavy)} kN for "
              f"{max(masses):g} kg at {max(run.options['speeds']):g} km/h, against static loads "
              f"of {_load_range(run)} kN; {lost_text}.")
    trends = _mass_trends(run, f"{peak}_1")
    if not trends:
        return common + f" No speed has {peak} for two masses, so the rows show no trend."
    text = common + " In the rows: " + "; ".join(
        f"at {speed:g} km/h {peak} {'rises' if last > first else 'falls'} from {kn(first)} to "
        f"{kn(last)} kN over {light_mass:g}-{heavy_mass:g} kg"
        for speed, (light_mass, first, heavy_mass, last) in trends.items()) + "."
    falls = [speed for speed, (_, first, _, last) in trends.items() if last < first]
    if peak == "P1" and falls:
        text += (" Where P1 falls with the mass, the heavier wheel reaches the kink less loaded, "
                 "which outweighs the larger impact of its mass; Jenkins' P1 has no such term.")
    if peak == "P2" and at_kink:
        text += (" P2 is the wheelset bouncing on the track; the cases in the air at the kink "
                 "land on it instead, which bends the P2 trend at their speeds.")
    return text


def _mass_trends(run, peak: str) -> dict:
    """``{speed [km/h]: (lightest mass, its peak, heaviest mass, its peak)}`` at the lowest and
    highest speed with the peak for two masses or more (the rows that have it)."""
    found = {}
    for speed, group in by_speed(ok_rows(run.rows)).items():
        have = sorted((r["vehicle.wheelset_mass"], r[peak]) for r in group if r[peak] is not None)
        if len(have) >= 2:
            found[speed] = (have[0][0], have[0][1], have[-1][0], have[-1][1])
    speeds = sorted(found)
    return {s: found[s] for s in ([speeds[0], speeds[-1]] if len(speeds) > 1 else speeds)}


STUDIES = [
    Study("pad-stiffness", "P1 and P2 against rail pad stiffness (Figure 7a)",
          _value_cases(PAD), _report(PAD, _pad_findings, "pad_stiffness.png"),
          {"speeds": SPEEDS_KMH, "values": tuple(float(v) for v in np.geomspace(1e7, 1e9, 7))},
          varied=("track.pad_stiffness", "vehicle.speed")),
    Study("support-stiffness", "P1 and P2 against support stiffness (Figure 7b)",
          _support_cases, _report(SUPPORT, _support_findings, "support_stiffness.png"),
          {"speeds": SPEEDS_KMH, "values": tuple(float(v) for v in np.geomspace(1e7, 1e9, 7))},
          varied=("track.support_stiffness", "vehicle.speed")),
    Study("wheelset-mass", "P1 and P2 against wheelset mass (Figure 7c)",
          _value_cases(MASS), _report(MASS, _mass_findings, "wheelset_mass.png"),
          {"speeds": SPEEDS_KMH, "values": (200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0)},
          varied=("vehicle.wheelset_mass", "vehicle.speed")),
]
