"""What ``simulation.approach_step`` changes on the default scenario (docs/guide.md, "Coarse approach").

For each approach step H (0: the fine run, the reference) the macro steps, P1, P2 and the largest
force of both wheels, and the largest of their relative differences to the fine run; for the
monolithic solver, larger steps with ``check_step = false``, the co-simulation, and the studies'
``start_position = "auto"``.  Writes ``docs/investigations/approach.md`` (about 15 s):

    .venv/bin/python docs/investigations/approach.py

``--solver``, ``--steps``, ``--start``, ``--unchecked`` print one table of that choice instead
(``--start``: ``vehicle.start_position`` [m] or ``auto``; ``--unchecked``: ``check_step = false``).
"""
import argparse
import time
from pathlib import Path

from railjoint import load_scenario, simulate
from railjoint.atomic import write_atomic

PAGE = Path(__file__).with_suffix(".md")
COMMAND = ".venv/bin/python docs/investigations/approach.py"
KEYS = ("P1", "P2", "max_force")
STEPS = "0,4e-5,1e-4,2e-4"
#: (heading, solver, steps, start, unchecked): the page's tables
SECTIONS = (
    ("Monolithic solver, default start", "monolithic", STEPS, None, False),
    ("Monolithic solver, steps beyond the sleeper-passing limit (`--steps 0,1e-4,1e-3,5e-3 --unchecked`)",
     "monolithic", "0,1e-4,1e-3,5e-3", None, True),
    ("Co-simulation (`--solver cosim`)", "cosim", STEPS, None, False),
    ('Monolithic solver, `vehicle.start_position = "auto"` (`--start auto`)', "monolithic", STEPS, "auto", False),
)


def peaks(result) -> list:
    """P1, P2 and the largest force of the leading and the trailing wheel [N] (None: no peak)."""
    return [wheel[key] for wheel in result.summary["wheels"] for key in KEYS]


def kn(value) -> str:
    return "none" if value is None else f"{value / 1e3:.6f}"


def table(solver: str, steps: str, start, unchecked: bool) -> list[str]:
    """The Markdown table of one solver and start over the approach steps ``steps``."""
    vehicle = {} if start is None else {"start_position": start if start == "auto" else float(start)}
    lines = ["| approach_step [s] | macro steps | P1 (1) [kN] | P2 (1) [kN] | max force (1) [kN] "
             "| P1 (2) [kN] | P2 (2) [kN] | max force (2) [kN] | largest relative difference to the fine run |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    print("\n".join(lines), flush=True)
    reference = None
    for text in steps.split(","):
        simulation = {"approach_step": float(text), "solver": solver, "check_step": not unchecked}
        result = simulate(load_scenario(vehicle=vehicle, simulation=simulation))
        values = peaks(result)
        reference = reference or values
        worst = max((abs(a - b) / abs(b) for a, b in zip(values, reference) if a is not None and b is not None),
                    default=float("nan"))
        lines.append(f"| {float(text):g} | {len(result.time) - 1:,} | "
                     + " | ".join(kn(v) for v in values) + f" | {worst:.2g} |")
        print(lines[-1], flush=True)
    return lines


def page() -> str:
    lines = ["# Coarse approach: what `simulation.approach_step` changes", "",
             "`simulation.approach_step = H` runs the level rail before the joint with the macro step H "
             "and switches to `simulation.step` (2e-5 s) 10 ms before the leading wheel reaches the dip. "
             "This page measures what that costs in accuracy on the default scenario: for each H the "
             "macro steps taken and P1, P2 and the largest force of the leading (1) and trailing (2) "
             "wheel, and the largest of their six relative differences to the fine run (H = 0, the "
             "first row of each table), so that a coarse approach can be used knowing how far it moves "
             "the peaks (docs/guide.md, \"Coarse approach\"; `tests/solvers/test_approach.py` bounds the "
             "difference at 1e-6).", "",
             "Regenerate this page (about 15 s):", "", "    " + COMMAND, ""]
    for heading, solver, steps, start, unchecked in SECTIONS:
        print(heading, flush=True)
        lines += [f"## {heading}", ""] + table(solver, steps, start, unchecked) + [""]
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver", choices=("monolithic", "cosim"), help="one table: this solver")
    parser.add_argument("--steps", help=f"one table: these approach steps [s], comma-separated, the first "
                        f"the reference (default {STEPS})")
    parser.add_argument("--start", help="one table: vehicle.start_position [m] or auto")
    parser.add_argument("--unchecked", action="store_true", help="one table: simulation.check_step = false")
    args = parser.parse_args(argv)
    if args.solver or args.steps or args.start or args.unchecked:
        table(args.solver or "monolithic", args.steps or STEPS, args.start, args.unchecked)
        return
    started = time.perf_counter()
    write_atomic(PAGE, page().encode())
    print(f"wrote {PAGE} in {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
