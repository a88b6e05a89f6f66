"""The formula studies: ``formulas`` (Figures 8-9, no simulation) and ``speed-comparison``
(Figure 10, Table 3: simulated P2 against speed for two vehicles beside Jenkins and GM/TT0088,
with optional measured points).

Jenkins' P2 is evaluated on the scenario's equivalent track (docs/formulas.md); GM/TT0088 as
the standard is written (Az = 20 mrad, its own track: :func:`railjoint.formulas.gmtt0088_p2`).
"""
import csv
from pathlib import Path

import numpy as np

from ... import formulas, scenario
from ...scenario import shipped
from ...formulas import GMTT0088_P2_LIMIT
from ...atomic import write_csv
from .common import (KMH, SPEEDS_KMH, Study, check_scenario, contact_note, header, kn, ok_rows,
                           passage_timing, pct, scenario_of, table, variant, tidy)
from .plots import formula_panels, pyplot, save
from .trends import crossing, slope

#: The two vehicles of the speed comparison (illustrative values, see the files): scenario files
#: shipped with the package (``railjoint/scenarios``, :func:`railjoint.scenario.shipped`).
VEHICLES = (str(shipped("passenger")), str(shipped("locomotive")))
#: Ranges of the formula figures (SI units).
RAIL_MASSES = np.linspace(30.0, 90.0, 25)          # [kg/m]
UNSPRUNG_MASSES = np.linspace(200.0, 2500.0, 24)   # [kg]
TRACK_STIFFNESSES = np.linspace(50e6, 300e6, 26)   # [N/m]
JOINT_ANGLES = np.linspace(0.0, 0.05, 26)          # [rad]
GM_UNSPRUNG_MASSES = np.linspace(200.0, 3000.0, 29)  # [kg]
GM_WHEEL_LOADS = np.linspace(40e3, 160e3, 25)        # [N]
MEASURED_COLUMNS = ("vehicle", "speed_kmh", "P2_kN")


# --- formulas (Figures 8-9) ------------------------------------------------------------------------

def _jenkins_inputs(base: dict) -> dict:
    """P0, 2a, m_u and the equivalent track of the base scenario (:func:`formulas_for`)."""
    v = formulas.formulas_for(base)
    return {"p0": v["P0"], "angle": v["joint_angle"], "m_u": base["vehicle"]["wheelset_mass"],
            "m_t": v["track_mass"], "k_t": v["track_stiffness"], "c_t": v["track_damping"]}


def _rail_track_mass(base: dict, rail_mass: float) -> float:
    t = dict(base["track"], rail_mass=rail_mass)
    return formulas.jenkins_track_parameters(
        t["rail_mass"], t["rail_youngs_modulus"], t["rail_second_moment"], t["sleeper_spacing"],
        t["pad_stiffness"], t["pad_damping"], t["sleeper_mass"], t["support_stiffness"],
        t["support_damping"])["track_mass"]


def formula_rows(base: dict, speeds_kmh) -> list[dict]:
    """Every point of Figures 8 (Jenkins P2) and 9 (GM/TT0088 P2), one dict per point and speed."""
    j, v_base = _jenkins_inputs(base), base["vehicle"]
    p0_of = lambda m: formulas.static_wheel_load(v_base["carbody_mass"], v_base["bogie_mass"], m)

    def jenkins(speed, p0=j["p0"], angle=j["angle"], m_u=j["m_u"], m_t=j["m_t"], k_t=j["k_t"]):
        return formulas.jenkins_p2(p0, angle, speed, m_u, m_t, k_t, j["c_t"])

    curves = [
        ("8a", "Jenkins", "rail mass", "kg/m", RAIL_MASSES,
         lambda v, x: jenkins(v, m_t=_rail_track_mass(base, x))),
        ("8b", "Jenkins", "unsprung mass", "kg", UNSPRUNG_MASSES,
         lambda v, x: jenkins(v, p0=p0_of(x), m_u=x)),
        ("8c", "Jenkins", "foundation stiffness k_t", "N/m", TRACK_STIFFNESSES,
         lambda v, x: jenkins(v, k_t=x)),
        ("8d", "Jenkins", "joint angle 2a", "rad", JOINT_ANGLES, lambda v, x: jenkins(v, angle=x)),
        ("9a", "GM/TT0088", "unsprung mass", "kg", GM_UNSPRUNG_MASSES,
         lambda v, x: formulas.gmtt0088_p2(j["p0"], v, x)),
        ("9b", "GM/TT0088", "static wheel load", "N", GM_WHEEL_LOADS,
         lambda v, x: formulas.gmtt0088_p2(x, v, j["m_u"])),
    ]
    rows = []
    for figure, formula, parameter, unit, grid, p2 in curves:
        for speed in speeds_kmh:
            for x in grid:
                value = float(p2(speed * KMH, float(x)))
                rows.append({"figure": figure, "formula": formula, "parameter": parameter,
                             "unit": unit, "value": float(x), "speed_kmh": float(speed),
                             "P2": value, "passes_limit": bool(value <= GMTT0088_P2_LIMIT)})
    return rows


def _curve(rows, figure, speed):
    points = [(r["value"], r["P2"]) for r in rows if r["figure"] == figure and r["speed_kmh"] == speed]
    return [p[0] for p in points], [p[1] for p in points]


def _formulas_report(run, folder):
    rows = formula_rows(run.base, run.options["speeds"])
    _write_dicts(folder / "formulas.csv", rows)
    speeds = run.options["speeds"]
    shown = {"8a": ("rail mass [kg/m]", 1.0), "8b": ("unsprung mass per wheel [kg]", 1.0),
             "8c": ("foundation (equivalent track) stiffness k_t [MN/m]", 1e-6),
             "8d": ("total joint angle 2a [mrad]", 1e3), "9a": ("unsprung mass per wheel [kg]", 1.0),
             "9b": ("static wheel load Q [kN]", 1e-3)}

    def panels(figures):
        return [(shown[f][0], {s: (np.array(_curve(rows, f, s)[0]) * shown[f][1], _curve(rows, f, s)[1])
                               for s in speeds}) for f in figures]
    formula_panels(folder / "jenkins_p2.png", panels(("8a", "8b", "8c", "8d")),
                   "Figure 8: Jenkins P2 (the base scenario's equivalent track)")
    formula_panels(folder / "gmtt0088_p2.png", panels(("9a", "9b")),
                   "Figure 9: GM/TT0088 P2 (Az = 20 mrad, the standard's track)")
    (folder / "summary.md").write_text(_formulas_summary(run, rows, shown))


def _formulas_summary(run, rows, shown) -> str:
    j = _jenkins_inputs(run.base)
    lines = []
    for speed in run.options["speeds"]:
        cells = [f"{speed:g}", kn(formulas.jenkins_p2(j["p0"], j["angle"], speed * KMH, j["m_u"],
                                                        j["m_t"], j["k_t"], j["c_t"]))]
        for figure in ("8a", "8b", "8c", "8d"):
            x, p2 = _curve(rows, figure, speed)
            cells.append(f"{kn(p2[0])} -> {kn(p2[-1])}")
        for figure, scale, unit in (("9a", 1.0, "kg"), ("9b", 1e-3, "kN")):
            limit = crossing(*_curve(rows, figure, speed), GMTT0088_P2_LIMIT)
            cells.append("never" if limit is None else f"{limit * scale:.0f} {unit}")
        gm = formulas.gmtt0088_p2(j["p0"], speed * KMH, j["m_u"])
        cells.append(f"{kn(gm)} ({'pass' if gm <= GMTT0088_P2_LIMIT else 'FAIL'})")
        lines.append(cells)
    ranges = {f: _range_text(rows, f, *shown[f]) for f in shown}
    return "\n".join([
        f"# Study `{run.study.name}`: {run.study.title}", "",
        f"- base scenario: the default{_settings_text(run)}; no simulation, {len(rows)} formula points",
        f"- equivalent track of the base scenario (docs/formulas.md): m_t = {j['m_t']:.1f} kg, "
        f"k_t = {j['k_t'] / 1e6:.1f} MN/m, c_t = {j['c_t'] / 1e3:.1f} kN s/m; P0 = {kn(j['p0'])} kN, "
        f"2a = {j['angle'] * 1e3:.1f} mrad, m_u = {j['m_u']:g} kg", "",
        "## P2 per speed [kN]\n",
        table(["speed [km/h]", "Jenkins P2 (base)", f"8a rail mass {ranges['8a']}",
               f"8b unsprung mass {ranges['8b']}", f"8c k_t {ranges['8c']}",
               f"8d angle {ranges['8d']}", "9a GM/TT0088: Mu reaching 322 kN",
               "9b GM/TT0088: Q reaching 322 kN", "GM/TT0088 P2 of the base vehicle"], lines), "",
        "Jenkins (Figure 8) varies one input at a time about the base scenario: rail mass through "
        "the equivalent track mass m_t; unsprung mass with the static load following it "
        "(P0 = ((M_c + M_b)/2 + m_u) g); k_t directly, with m_t and c_t held; the angle directly. "
        "GM/TT0088 (Figure 9) uses its fixed Az = 20 mrad and track; Figure 9a holds the base "
        "static load, 9b the base unsprung mass. The 322 kN limit is drawn in every panel.", "",
        "The paper states no numbers for Figures 8-9 to set these against; compare the figures.", "",
        "Figures: `jenkins_p2.png` (Figure 8), `gmtt0088_p2.png` (Figure 9). Rows: `formulas.csv`.\n"])


def _range_text(rows, figure, label, scale):
    values = [r["value"] for r in rows if r["figure"] == figure]
    unit = label[label.index("[") + 1:-1]
    return f"{min(values) * scale:g}-{max(values) * scale:g} {unit}"


def _settings_text(run) -> str:
    items = [o for o in run.overrides if not o.strip().startswith("study.")]
    return ", with " + ", ".join(f"`{o}`" for o in items) if items else ""


def _write_dicts(path, rows) -> None:
    write_csv(path, list(rows[0]) if rows else [], (list(r.values()) for r in rows))


# --- speed comparison (Figure 10, Table 3) ----------------------------------------------------------

def read_measured(path) -> list[dict]:
    """Measured P2 points: a CSV with columns ``vehicle`` (a vehicle scenario's name, its file
    stem), ``speed_kmh`` [km/h] and ``P2_kN`` [kN]; other columns (e.g. ``source``) are kept."""
    try:
        with open(path, newline="") as file:
            rows = list(csv.DictReader(file))
    except OSError as error:
        raise scenario.ScenarioError(f"study.measured: cannot read {path}: {error}") from None
    check_scenario(bool(rows) and all(c in rows[0] for c in MEASURED_COLUMNS),
                   f"study.measured: {path} needs the columns {', '.join(MEASURED_COLUMNS)}")
    out = []
    for line, row in enumerate(rows, start=2):
        try:
            out.append({**row, "speed_kmh": float(row["speed_kmh"]), "P2": float(row["P2_kN"]) * 1e3})
        except (TypeError, ValueError):
            raise scenario.ScenarioError(f"study.measured: {path} line {line}: speed_kmh and P2_kN "
                                         f"must be numbers, got {row!r}") from None
        check_scenario(out[-1]["speed_kmh"] > 0, f"study.measured: {path} line {line}: "
                                                 f"speed_kmh must be > 0")
    return out


def _vehicles(run) -> dict:
    """``{name: scenario}`` of the vehicle files with the ``--set`` overrides applied."""
    settings = [o for o in run.overrides if not o.strip().startswith("study.")]
    out = {}
    for path in run.options["vehicles"]:
        check_scenario(Path(path).is_file(), f"study.vehicles: no such scenario file {path!r}")
        s = scenario.load(path, settings)
        check_scenario(s["name"] not in out, f"study.vehicles: two vehicles named {s['name']!r}")
        out[s["name"]] = s
    return out


def _measured(run, names) -> list:
    if not run.options["measured"]:
        return []
    points = read_measured(run.options["measured"])
    for p in points:
        check_scenario(p["vehicle"] in names, f"study.measured: unknown vehicle {p['vehicle']!r}; "
                                              f"vehicles: {', '.join(names)}")
    return points


def _speed_cases(run):
    vehicles = _vehicles(run)
    measured = _measured(run, list(vehicles))
    cases = []
    for name, s in vehicles.items():
        speeds = sorted({*run.options["speeds"], *(p["speed_kmh"] for p in measured
                                                   if p["vehicle"] == name)})
        for speed in speeds:
            cases.append(passage_timing(variant(s, {"vehicle": {"speed": speed * KMH}}),
                                        given=run.given))
    return cases


def _with_formulas(row) -> dict:
    s = scenario_of(row)
    v = formulas.formulas_for(s)
    return {**row, "speed_kmh": round(row["vehicle.speed"] / KMH, 6), "jenkins_P2": v["jenkins_P2"],
            "gmtt0088_P2": v["gmtt0088_P2"]}


def _speed_report(run, folder):
    rows = [_with_formulas(r) for r in run.rows]
    names = list(dict.fromkeys(r["name"] for r in rows))
    measured = _measured(run, names)
    lookup = {(p["vehicle"], p["speed_kmh"]): p["P2"] for p in measured}
    for r in rows:
        r["measured_P2"] = lookup.get((r["name"], r["speed_kmh"]))
    write_csv(folder / "speed_comparison.csv", *tidy(rows,
              [("vehicle", lambda r: r["name"]), "speed_kmh", "vehicle.wheelset_mass",
               "jenkins_P2", "gmtt0088_P2", "measured_P2"]))
    _speed_figure(folder / "speed_comparison.png", rows, names, measured)
    text = [header(run, "vehicles " + ", ".join(f"`{n}`" for n in names) + "; speeds "
                   + ", ".join(f"{s:g}" for s in run.options["speeds"]) + " km/h"
                   + (f"; measured points from `{run.options['measured']}`" if measured else "")),
            _table3(rows, names, bool(measured)), _speed_trends(rows, names),
            "Figure: `speed_comparison.png` (Figure 10). Rows: `speed_comparison.csv`.\n"]
    (folder / "summary.md").write_text("\n".join(text))


def _speed_figure(path, rows, names, measured):
    plt = pyplot()
    fig, axes = plt.subplots(1, max(len(names), 1), figsize=(5.5 * max(len(names), 1), 4.5),
                             squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names):
        mine = sorted((r for r in rows if r["name"] == name), key=lambda r: r["speed_kmh"])
        v = [r["speed_kmh"] for r in mine]
        sim = [(r["speed_kmh"], r["P2_1"] / 1e3) for r in mine if r["P2_1"] is not None]
        if sim:
            ax.plot(*zip(*sim), "o-", label="simulated P2")
        ax.plot(v, [r["jenkins_P2"] / 1e3 for r in mine], "--", label="Jenkins P2")
        ax.plot(v, [r["gmtt0088_P2"] / 1e3 for r in mine], "-.", label="GM/TT0088 P2")
        points = [(p["speed_kmh"], p["P2"] / 1e3) for p in measured if p["vehicle"] == name]
        if points:
            ax.plot(*zip(*points), "kx", ms=8, label="measured")
        ax.axhline(GMTT0088_P2_LIMIT / 1e3, color="red", ls=":", lw=1.0, label="322 kN limit")
        ax.set_title(name)
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel("P2 [kN]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Figure 10: P2 against speed, simulated and by the formulas")
    save(fig, path)


def _table3(rows, names, measured: bool) -> str:
    lines = []
    for name in names:
        for r in sorted((r for r in rows if r["name"] == name), key=lambda r: r["speed_kmh"]):
            if measured and r["measured_P2"] is None:
                continue
            ref = r["measured_P2"] if measured else r["P2_1"]
            line = [name, f"{r['speed_kmh']:g}"] + ([kn(r["measured_P2"])] if measured else [])
            line += [kn(r["P2_1"]), kn(r["jenkins_P2"]), kn(r["gmtt0088_P2"])]
            line += [pct(_diff(x, ref)) for x in ((r["P2_1"],) if measured else ())
                     + (r["jenkins_P2"], r["gmtt0088_P2"])]
            sim_rise, jenkins_rise = _increments(r)
            line += [kn(r.get("F_kink_1")), kn(sim_rise), kn(jenkins_rise),
                     pct(_diff(jenkins_rise, sim_rise))]
            lines.append(line)
    base = "measured" if measured else "simulated"
    head = ["vehicle", "speed [km/h]"] + (["measured P2 [kN]"] if measured else [])
    head += ["simulated P2 [kN]", "Jenkins P2 [kN]", "GM/TT0088 P2 [kN]"]
    head += (["simulated vs measured"] if measured else []) + [f"Jenkins vs {base}",
                                                              f"GM/TT0088 vs {base}"]
    head += ["force before kink [kN]", "simulated P2 - force before kink [kN]",
             "Jenkins P2 - P0 [kN]", "Jenkins increment vs simulated"]
    return "\n".join([f"## Table 3: P2 and the differences to the {base} value\n",
                      table(head, lines), "",
                      "Differences are (value - reference) / reference. Jenkins uses each "
                      "vehicle's scenario (its joint and equivalent track); GM/TT0088 its fixed "
                      "20 mrad angle and track with the vehicle's speed, unsprung mass and static "
                      "load. Increments: Jenkins assumes the wheel carries P0 when it meets the "
                      "kink, but the dip's curvature has unloaded it by then (the force before "
                      "the kink, at the last step before the joint centre), so the simulated "
                      "increment P2 - force before kink is set against Jenkins' P2 - P0.", ""])


def _increments(r):
    """(simulated P2 - force before the kink, Jenkins P2 - P0) of a row [N]; None where missing."""
    sim = None if None in (r.get("P2_1"), r.get("F_kink_1")) else r["P2_1"] - r["F_kink_1"]
    jenkins = None if None in (r.get("jenkins_P2"), r.get("static_wheel_load")) else \
        r["jenkins_P2"] - r["static_wheel_load"]
    return sim, jenkins


def _diff(value, ref):
    return None if value is None or not ref else value / ref - 1.0


def _speed_trends(rows, names) -> str:
    lines = [_vehicle_trend(name, [r for r in ok_rows(rows) if r["name"] == name]) for name in names]
    if len(names) == 2:
        lines.append(_vehicle_ratio(rows, names))
    return "## Trends\n\n" + "\n".join(lines) + "\n\n" + contact_note(rows)


def _vehicle_trend(name, mine) -> str:
    """P2's slope against speed (simulated, Jenkins, GM/TT0088) and the formulas' mean offsets."""
    if not mine:
        return f"- `{name}`: no successful run"
    v = [r["speed_kmh"] for r in mine]
    slopes = ", ".join(f"{_per10(slope(v, [r[key] for r in mine]))} kN per 10 km/h ({label})"
                       for key, label in (("P2_1", "simulated"), ("jenkins_P2", "Jenkins"),
                                          ("gmtt0088_P2", "GM/TT0088")))
    jenkins = _mean_pct([_diff(r["jenkins_P2"], r["P2_1"]) for r in mine])
    gm = _mean_pct([_diff(r["gmtt0088_P2"], r["P2_1"]) for r in mine])
    rises = _mean_pct([_diff(j, sim) for sim, j in map(_increments, mine)])
    return (f"- `{name}` (unsprung mass {mine[0]['vehicle.wheelset_mass']:g} kg, static load "
            f"{kn(mine[0]['static_wheel_load'])} kN, joint angle "
            f"{8e3 * mine[0]['joint.depth'] / mine[0]['joint.length']:.1f} mrad): P2 rises {slopes}; "
            f"Jenkins lies {jenkins} and GM/TT0088 {gm} from the simulation on average; as "
            f"increments (Jenkins P2 - P0 against the simulated P2 - force before the kink) "
            f"Jenkins lies {rises} from the simulation on average")


def _per10(value) -> str:
    return "n/a" if value is None else f"{value * 10 / 1e3:+.1f}"


def _mean_pct(values) -> str:
    v = [x for x in values if x is not None]
    return "n/a" if not v else pct(float(np.mean(v)))


def _vehicle_ratio(rows, names) -> str:
    a = {r["speed_kmh"]: r["P2_1"] for r in ok_rows(rows) if r["name"] == names[0]}
    b = {r["speed_kmh"]: r["P2_1"] for r in ok_rows(rows) if r["name"] == names[1]}
    common = sorted(v for v in set(a) & set(b) if a[v] and b[v])
    if not common:
        return "- no common speed of the two vehicles ran"
    top = common[-1]
    return (f"- at {top:g} km/h the simulated P2 of `{names[1]}` is {pct(b[top] / a[top] - 1)} "
            f"from that of `{names[0]}`")


STUDIES = [
    Study("formulas", "Jenkins and GM/TT0088 P2 against track and vehicle parameters "
          "(Figures 8-9)", lambda run: [], _formulas_report, {"speeds": SPEEDS_KMH}),
    Study("speed-comparison", "P2 against speed for two vehicles, simulated and by the formulas "
          "(Figure 10, Table 3)", _speed_cases, _speed_report,
          {"speeds": SPEEDS_KMH, "vehicles": VEHICLES, "measured": ""}, varied=("vehicle.speed",)),
]
