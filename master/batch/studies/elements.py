"""The ``elements`` study (the paper's Table 1 and Figure 6): the maximum contact force and the
wall time for 1-7 beam elements per sleeper bay, and the force histories overlaid.

The cases keep their time series (``series=True``) and simulate both wheels' passages: the
paper's maximum force may come from either wheel.
"""
import numpy as np
from railjoint_track.mesh import TrackMesh

from ... import scenario
from ...atomic import write_csv
from .common import (Study, header, kn, ok_rows, pct, scenario_of, table, variant, verdict,
                           tidy)
from .plots import overlay
from .series import PASSAGE, both_passages, change, wheels

#: Maximum contact force [kN] per elements per bay 1-7 in the paper's Table 1 (Grossoni et al.
#: 2015, for its own unpublished parameters: a trend to compare, not values).
PAPER_TABLE1_FORCE_KN = (375.1, 389.7, 387.7, 385.8, 384.7, 383.7, 383.0)
#: "Converged": within this of the finest mesh's maximum force.
MESH_TOLERANCE = 0.005


def _elements_cases(run):
    return [both_passages(run)(variant(run.base, {"track": {"elements_per_bay": int(n)}}))
            for n in run.options["values"]]


def _dofs(row) -> int:
    return TrackMesh(scenario.track_parameters(scenario_of(row))).size


def _paper_force(n):
    return PAPER_TABLE1_FORCE_KN[n - 1] * 1e3 if 1 <= n <= len(PAPER_TABLE1_FORCE_KN) else None


def _first_converged(ns, forces):
    """The coarsest mesh from which every finer one is within MESH_TOLERANCE of the finest."""
    finest, first = forces[-1], None
    for n, f in zip(reversed(ns), reversed(forces)):
        if abs(f / finest - 1.0) > MESH_TOLERANCE:
            break
        first = n
    return first


def _elements_report(run, folder):
    rows = sorted(run.rows, key=lambda r: r["track.elements_per_bay"])
    n_of = lambda r: int(r["track.elements_per_bay"])
    write_csv(folder / "elements.csv", *tidy(rows,
              ["track.elements_per_bay", ("dofs", _dofs),
               ("paper_max_force", lambda r: _paper_force(n_of(r)))]))
    good = ok_rows(rows)
    text = [header(run, "elements_per_bay = " + ", ".join(str(n) for n in run.options["values"])
                   + "; both wheels across the joint")]
    if len(good) < 2:
        (folder / "summary.md").write_text("\n".join(text) + "\nToo few runs for a trend.\n")
        return
    series = {n_of(r): run.series(r) for r in good}
    _elements_figures(folder, good, series)
    text.append(_elements_tables(good, n_of))
    (folder / "summary.md").write_text("\n".join(text))


def _elements_figures(folder, good, series):
    panels = []
    for j in (1, 2):
        curves = []
        for r in good:
            s, data = scenario_of(r), series[int(r["track.elements_per_bay"])]
            t_c = wheels(data, s)[j - 1]["t_joint"]
            if t_c is not None:
                curves.append((f"{int(r['track.elements_per_bay'])} per bay",
                               (data["time"] - t_c) * 1e3, data[f"F{j}"] / 1e3))
        panels.append((f"wheel {j} force [kN]", curves))
    counts = sorted(int(r["track.elements_per_bay"]) for r in good)
    grid = f"{counts[0]}-{counts[-1]}" if len(counts) > 1 else f"{counts[0]}" if counts else "no"
    overlay(folder / "elements_force.png", panels,
            f"Figure 6: contact force for {grid} beam elements per bay, overlaid",
            xlabel="time after the wheel reaches the joint centre [ms]",
            xlim=tuple(1e3 * w for w in PASSAGE))
    ns = [int(r["track.elements_per_bay"]) for r in good]
    curves = [("this model", ns, [100 * (r["max_force"] / good[-1]["max_force"] - 1) for r in good])]
    finest = _paper_force(ns[-1])
    paper = [(n, 100 * (_paper_force(n) / finest - 1)) for n in ns if finest and _paper_force(n)]
    if paper:
        curves.append(("paper, Table 1", [n for n, _ in paper], [v for _, v in paper]))
    panels = [("max force / finest mesh's - 1 [%]", curves),
              ("wall time [s]", [("this model", ns, [r["wall_time"] for r in good])])]
    overlay(folder / "elements_convergence.png", panels,
            "Table 1: maximum contact force and wall time against elements per bay",
            xlabel="beam elements per sleeper bay", integer_x=True)


def _elements_tables(good, n_of) -> str:
    ns = [n_of(r) for r in good]
    forces = [r["max_force"] for r in good]
    paper = [_paper_force(n) for n in ns]
    lines = [[n, _dofs(r), kn(r["max_force"], 2), pct(change(forces[-1], r["max_force"]), 2),
              kn(r["P1_1"]), kn(r["P2_1"]), kn(r["P1_2"]), kn(r["P2_2"]),
              f"{r['mean_iterations']:.2f}", f"{r['wall_time']:.2f}", kn(p, 1),
              pct(change(paper[-1], p), 2) if p and paper[-1] else "n/a"]
             for n, r, p in zip(ns, good, paper)]
    ours_first = _first_converged(ns, forces)
    paper_first = _first_converged(ns, paper) if all(paper) else None
    total = change(forces[0], forces[-1])
    paper_total = change(paper[0], paper[-1]) if all(paper) else None
    walls = [r["wall_time"] for r in good]
    return "\n".join([
        "## Table 1: maximum contact force of either wheel and wall time\n",
        table(["elements per bay", "track DOFs", "max force [kN]", "vs finest", "P1 w1 [kN]",
               "P2 w1 [kN]", "P1 w2 [kN]", "P2 w2 [kN]", "mean iterations", "wall time [s]",
               "paper max force [kN]", "paper vs finest"], lines), "",
        "## Trends\n",
        f"- max force from {ns[0]} to {ns[-1]} elements per bay: {pct(total, 2)} (paper: "
        f"{pct(paper_total, 2)});",
        f"- within {100 * MESH_TOLERANCE:g} % of the finest mesh from {ours_first} elements per "
        f"bay on (paper: from {paper_first});",
        f"- wall time {walls[0]:.2f} s at {ns[0]} and {walls[-1]:.2f} s at {ns[-1]} elements per "
        f"bay ({walls[-1] / walls[0]:.2f}x) while the track DOFs grow "
        f"{_dofs(good[-1]) / _dofs(good[0]):.1f}x (cases ran in parallel, so the times are "
        f"indicative; mean coupling iterations per step: {good[0]['mean_iterations']:.2f} and "
        f"{good[-1]['mean_iterations']:.2f}).", "",
        _elements_findings(good, ns, forces, paper, ours_first, paper_first),
        "", "Figures: `elements_force.png` (Figure 6), `elements_convergence.png`. Rows: "
        "`elements.csv`.\n"])


def _peak_name(peak: str) -> str:
    return "the P1 peak" if peak == "P1" else "a later peak, near P2"


def _furthest_is_coarsest(forces) -> bool:
    errors = [abs(f / forces[-1] - 1.0) for f in forces]
    return int(np.argmax(errors)) == 0


def _elements_findings(good, ns, forces, paper, ours_first, paper_first) -> str:
    """Table 1 against this model: where the coarse mesh errs, and to which side."""
    have_paper = all(paper) and len(ns) >= 2
    coarse = change(forces[-1], forces[0])
    paper_coarse = change(paper[-1], paper[0]) if have_paper else None
    settles = ours_first is not None and ours_first < ns[-1]
    rows = [["the coarsest mesh is the furthest from the finest, and the force settles as the "
             f"mesh refines (within {100 * MESH_TOLERANCE:g} % from {paper_first} elements per bay)",
             f"furthest: {ns[int(np.argmax([abs(f / forces[-1] - 1) for f in forces]))]} "
             f"element(s) per bay; within {100 * MESH_TOLERANCE:g} % from {ours_first}",
             verdict(_furthest_is_coarsest(forces) and settles) if have_paper else "n/a"],
            [f"the coarsest mesh gives a lower max force ({pct(paper_coarse, 1)} against the finest)",
             f"{pct(coarse, 1)}",
             verdict(bool(np.sign(coarse) == np.sign(paper_coarse))) if have_paper else "n/a"]]
    p1_coarse, p1_fine = good[0]["P1_1"], good[-1]["P1_1"]
    where = [("P1" if r["max_force"] - max(r["P1_1"] or 0, r["P1_2"] or 0) < 1.0 else "P2")
             for r in (good[0], good[-1])]
    return "\n".join([
        "## Findings against the paper (Table 1)\n",
        table(["#", "paper", "this model", "verdict"],
              [[i, *r] for i, r in enumerate(rows, start=1)]), "",
        "Why: the rail's deflection under the wheel includes the loaded element's own (local) "
        "deflection, so a coarse mesh is exact in statics for a point load and what the mesh "
        "still changes is the dynamic response of the discretised rail: "
        f"the leading wheel's P1 is {kn(p1_coarse)} kN at {ns[0]} and "
        f"{kn(p1_fine)} kN at {ns[-1]} elements per bay (the maximum force is "
        f"{_peak_name(where[0])} at {ns[0]} and {_peak_name(where[1])} at {ns[-1]} elements per "
        "bay). The paper's coarsest mesh errs the other way; its element formulation or the way "
        "it places the contact load between nodes may differ, which we could not check. The "
        f"absolute forces differ from the paper's ({kn(paper[-1])} against {kn(forces[-1])} kN at "
        "the finest mesh: the paper's Table 1 case or model is not this default scenario), so "
        "only the convergence is compared."])


STUDIES = [
    Study("elements", "beam elements per sleeper bay: wall time and maximum force (Table 1, "
          "Figure 6)", _elements_cases, _elements_report, {"values": (1, 2, 3, 4, 5, 6, 7)},
          varied=("track.elements_per_bay",), series=True),
]
