"""The ``joint-shape`` study (the paper's Figure 7d): P1 and P2 of the leading wheel for the
paper's four dipped joints of equal total angle 8D/L = 32 mrad, (D, L) = (1 mm, 0.25 m),
(2 mm, 0.5 m), (4 mm, 1 m) and (6 mm, 1.5 m), for several speeds.

Each case simulates the leading wheel's joint passage only (:func:`passage_timing`); the
leading wheel starts L/2 + 0.75 m before the joint centre, so on level rail for every shape.
"""
from ... import formulas
from ...atomic import write_csv
from .common import (KMH, SPEEDS_KMH, Study, by_speed, contact_note, count_text,
                           csv_name, curvature_unloading, findings_md, header, kn, middle_speed,
                           ok_rows, pct, range_text, speed_cases, table, variant, tidy)
from .plots import peaks_against
from .trends import spread

#: "Changes": the spread of a peak over the four joint shapes is at least this.
SHAPE_EFFECT = 0.05
#: The paper's joint shapes (D [m], L [m]): total angle 8D/L = 32 mrad each.
PAPER_SHAPES = ((0.001, 0.25), (0.002, 0.5), (0.004, 1.0), (0.006, 1.5))


def _shape_cases(run):
    return speed_cases(run, [{"joint": {"depth": float(d), "length": float(length)}}
                             for d, length in run.options["shapes"]])


def _shape_findings(run):
    lines, flags, p1_spreads, p2_spreads = [], [], [], []
    for speed, group in by_speed(ok_rows(run.rows)).items():
        s1 = spread([r["P1_1"] for r in group])
        s2 = spread([r["P2_1"] for r in group])
        flags.append(None if s1 is None or s2 is None
                     else bool(s1 >= SHAPE_EFFECT and s2 >= SHAPE_EFFECT))
        p1_spreads.append(s1), p2_spreads.append(s2)
        lines.append([f"{speed:g}", pct(s1), pct(s2)])
    trends = table(["speed [km/h]", "P1 spread over the shapes (max-min)/min",
                    "P2 spread (max-min)/min"], lines)
    angles = sorted({round(8 * d / length * 1e3, 6) for d, length in run.options["shapes"]})
    v = middle_speed(run)
    m_u = run.base["vehicle"]["wheelset_mass"]
    unload = ", ".join(f"{kn(curvature_unloading(m_u, v * KMH, d, length))} kN (L = {length:g} m)"
                       for d, length in run.options["shapes"])
    found = [{"paper": "at a fixed total angle 8D/L, the joint shape still changes both P1 and P2",
              "ours": f"total angles {', '.join(f'{a:g}' for a in angles)} mrad; spread over the "
                      f"shapes: P1 {range_text(p1_spreads)}, P2 {range_text(p2_spreads)}; both "
                      f"at least {100 * SHAPE_EFFECT:g} % at {count_text(flags)}",
              "agrees": (flags),
              "why": _shape_why(run, v, unload)}]
    return trends, found


def _grows_with_length(group) -> bool | None:
    """True when P1 and P2 both grow with the joint length L over the shapes of one speed."""
    group = sorted(group, key=lambda r: r["joint.length"])
    peaks = [[r[k] for r in group] for k in ("P1_1", "P2_1")]
    if len(group) < 2 or any(None in p for p in peaks):
        return None
    return all(b > a for p in peaks for a, b in zip(p, p[1:]))


def _shape_why(run, speed, unload) -> str:
    s = variant(run.base, {"vehicle": {"speed": speed * KMH}})
    d, length = run.options["shapes"][0]
    jenkins = formulas.formulas_for(variant(s, {"joint": {"depth": d, "length": length}}))
    grows = [_grows_with_length(g) for g in by_speed(ok_rows(run.rows)).values()]
    return (f"Jenkins' P1 and P2 depend on the angle only (at {speed:g} km/h "
            f"{kn(jenkins['jenkins_P1'])} and {kn(jenkins['jenkins_P2'])} kN for every shape of "
            f"this angle), so they cannot tell these joints apart. In the simulation the wheel "
            f"first follows the dip's curvature 8D/L^2 = angle/L, which unloads it by "
            f"m_u V^2 angle/L before the kink: at {speed:g} km/h {unload}. The short, sharply "
            f"curved dips unload the wheel most, and both P1 and P2 grow with L at "
            f"{count_text(grows)}.")


def _shape_report(run, folder):
    length = lambda r: r["joint.length"]
    write_csv(folder / csv_name(run), *tidy(run.rows,
              [("speed_kmh", lambda r: round(r["vehicle.speed"] / KMH, 6)), "joint.depth",
               "joint.length", ("joint_angle", lambda r: 8 * r["joint.depth"] / r["joint.length"])]))
    shapes = run.options["shapes"]
    ticks = ([length for _, length in shapes],
             [f"{d * 1e3:g} mm\n{length:g} m" for d, length in shapes])
    peaks_against(folder / "joint_shape.png", ok_rows(run.rows), length,
                  "joint shape: depth D and length L (total angle 8D/L)", run.study.title,
                  xticks=ticks)
    trends, found = _shape_findings(run)
    lines = []
    for d, length_value in shapes:
        line = [f"{d * 1e3:g} mm", f"{length_value:g} m", f"{8 * d / length_value * 1e3:.1f}"]
        for speed, group in by_speed(run.rows).items():
            r = next((r for r in group
                      if r["joint.depth"] == d and r["joint.length"] == length_value), None)
            line.append("failed" if r is None or r["status"] != "ok"
                        else f"{kn(r['P1_1'])} / {kn(r['P2_1'])}")
        lines.append(line)
    results = table(["D", "L", "8D/L [mrad]"] + [f"{s:g} km/h" for s in by_speed(run.rows)], lines)
    text = [header(run, "(D, L) = " + ", ".join(f"({d * 1e3:g} mm, {length:g} m)"
                                                for d, length in shapes)
                   + "; speeds " + ", ".join(f"{s:g}" for s in run.options["speeds"]) + " km/h"),
            "## P1 / P2 of the leading wheel [kN]\n", results, "", contact_note(run.rows),
            "## Trends per speed\n", trends,
            "", findings_md(found),
            f"Figure: `joint_shape.png` (P1 and P2 of the leading wheel against the joint "
            f"shape, one line per speed). Rows: `{csv_name(run)}`.\n"]
    (folder / "summary.md").write_text("\n".join(text))


STUDIES = [
    Study("joint-shape", "P1 and P2 for joints of equal total angle 8D/L (Figure 7d)",
          _shape_cases, _shape_report, {"speeds": SPEEDS_KMH, "shapes": PAPER_SHAPES},
          varied=("joint.depth", "joint.length", "vehicle.speed")),
]
