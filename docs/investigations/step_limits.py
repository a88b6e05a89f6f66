"""The measurements behind docs/limits.md: P1, P2 and the largest force of the leading wheel
against the step for each solver and coupling (short passage), and the wall time of a step
against the mesh.  Writes ``docs/investigations/step_limits.md`` (about 10 s):

    .venv/bin/python docs/investigations/step_limits.py
"""
import os
import platform
import time
from pathlib import Path

from railjoint import scenario
from pages import write_page  # docs/investigations/pages.py, beside this script
from railjoint.simulation import simulate

PAGE = Path(__file__).with_suffix(".md")
COMMAND = ".venv/bin/python docs/investigations/step_limits.py"
SHORT = ["vehicle.start_position=26.3", "simulation.duration=0.07", "simulation.check_step=false"]
SCHEMES = (("monolithic", "iterative"), ("cosim", "iterative"), ("cosim", "explicit"), ("cosim", "jacobi"))
STEPS = (1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3)
MESHES = (4, 16, 32)


def kn(value) -> str:
    return "none" if value is None else f"{value / 1e3:.2f}"


def step_scan() -> dict:
    """``{(solver, coupling, step): leading wheel's peaks dict, or the failure's exception name}``."""
    results = {}
    for solver, coupling in SCHEMES:
        for h in STEPS:
            s = scenario.load(None, SHORT + [f"simulation.step={h}", f'simulation.solver="{solver}"',
                                             f'simulation.coupling="{coupling}"'])
            try:
                results[solver, coupling, h] = simulate(s).summary["wheels"][0]
            except Exception as error:  # a run that fails is a result here
                results[solver, coupling, h] = type(error).__name__
            print(solver, coupling, h, flush=True)
    return results


def step_rows(results: dict, solver: str, coupling: str, references: dict) -> list[str]:
    """The table of one solver and coupling; P1 also relative to the monolithic solver's at
    ``references`` ``{step: P1}``."""
    rows = ["| step [s] | P1 [kN] | " + " | ".join(f"P1 vs the monolithic solver at {h:g} s [%]" for h in references)
            + " | P2 [kN] | max force [kN] |",
            "| ---: | ---: | " + " | ".join("---:" for _ in references) + " | ---: | ---: |"]
    for h in STEPS:
        w = results[solver, coupling, h]
        if isinstance(w, str):
            rows.append(f"| {h:g} | failed: {w} | " + " | ".join("" for _ in references) + " | | |")
            continue
        changes = ["" if w["P1"] is None else f"{(w['P1'] / p1 - 1) * 100:+.2f}" for p1 in references.values()]
        rows.append(f"| {h:g} | {kn(w['P1'])} | " + " | ".join(changes) + f" | {kn(w['P2'])} | {kn(w['max_force'])} |")
    return rows


def cost_rows() -> list[str]:
    rows = ["| solver | elements per bay | macro steps | wall time a step [ms] |", "| --- | ---: | ---: | ---: |"]
    for solver in ("cosim", "monolithic"):
        for elements in MESHES:
            s = scenario.load(None, ["vehicle.start_position=26.3", "simulation.duration=0.02",
                                     f"track.elements_per_bay={elements}", f'simulation.solver="{solver}"'])
            started = time.perf_counter()
            r = simulate(s)
            steps = r.summary["steps"]
            rows.append(f"| {solver} | {elements} | {steps:,} | {1e3 * (time.perf_counter() - started) / steps:.3f} |")
            print(rows[-1], flush=True)
    return rows


def page() -> str:
    lines = ["# Step limits: peaks against the step, cost of a step", "",
             "`railjoint run` refuses a step that cannot resolve P1 or whose lagged coupling is unstable "
             "(docs/limits.md). This page gives the measurements those limits are checked against: the "
             "leading wheel's first impact peak P1, its P2 and its largest force on a short passage of the "
             "default scenario (`vehicle.start_position = 26.3`, `simulation.duration = 0.07`, "
             "`simulation.check_step = false`) at steps from 1e-5 to 1e-3 s, with the monolithic solver and "
             "the co-simulation's iterative, explicit and Jacobi couplings; and the wall time of a macro "
             "step at 4, 16 and 32 elements per bay (docs/limits.md, \"Run-time estimate and step count\"). "
             "\"none\": "
             "`railjoint.results.peaks.wheel_peaks` finds no such peak in the run; \"failed\": the run "
             "raised that error; P1 is also given relative to the monolithic solver's at 1e-5 s and at the "
             "default step 2e-5 s.", "",
             "Regenerate this page (about 10 s):", "", "    " + COMMAND, ""]
    results = step_scan()
    references = {h: results["monolithic", "iterative", h]["P1"] for h in (1e-5, 2e-5)}  # 2e-5 s: the default
    for solver, coupling in SCHEMES:
        lines += [f"## Co-simulation, {coupling} coupling" if solver == "cosim" else "## Monolithic solver", ""]
        lines += step_rows(results, solver, coupling, references) + [""]
    lines += ["## Wall time of a step against the mesh", "",
              "1000 macro steps (`vehicle.start_position = 26.3`, `simulation.duration = 0.02`, default step), "
              "iterative coupling; the whole run's wall time (`railjoint.simulate`, FMU loading included) "
              f"over its macro steps, on {os.cpu_count()} cores ({platform.machine()}, Python "
              f"{platform.python_version()}); wall times on a shared machine vary between identical runs.", ""]
    lines += cost_rows()
    return "\n".join(lines) + "\n"


def main() -> None:
    write_page(PAGE, page)


if __name__ == "__main__":
    main()
