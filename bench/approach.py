"""What ``simulation.approach_step`` changes on the default scenario (README, "Coarse approach").

For each approach step (0: the fine run, the reference), with the monolithic solver (and
``--solver cosim`` for the co-simulation): the macro steps taken, P1 and P2 of both wheels, the
largest force, and the largest of their relative differences to the fine run.

Run from the repository root: ``.venv/bin/python bench/approach.py [--solver monolithic|cosim]
[--steps 0,4e-5,1e-4,2e-4] [--start 24.0] [--unchecked]``: ``--start`` sets
``vehicle.start_position`` (default: the default scenario's 10 m of run-in; ``auto`` the
studies' 0.75 m before the dip), ``--unchecked`` admits steps beyond the sleeper-passing limit
(``simulation.check_step = false``).
"""
import argparse

from railjoint import load_scenario, simulate

KEYS = ("P1", "P2", "max_force")


def peaks(result) -> list[float]:
    """P1, P2 and the largest force of both wheels [N]."""
    return [wheel[key] for wheel in result.summary["wheels"] for key in KEYS]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver", default="monolithic", choices=("monolithic", "cosim"))
    parser.add_argument("--steps", default="0,4e-5,1e-4,2e-4",
                        help="approach steps [s], comma-separated; the first is the reference")
    parser.add_argument("--start", help="vehicle.start_position [m] or auto")
    parser.add_argument("--unchecked", action="store_true", help="simulation.check_step = false")
    args = parser.parse_args(argv)
    vehicle = {} if args.start is None else {
        "start_position": args.start if args.start == "auto" else float(args.start)}
    if args.start is not None:
        vehicle_note = f"vehicle.start_position = {args.start}"
    else:
        vehicle_note = "the default start"
    reference = None
    print(f"Default scenario ({vehicle_note}), {args.solver} solver; (1) leading, (2) trailing wheel; "
          f"the difference is the largest over P1, P2 and the largest force of both wheels.\n")
    print("| approach_step [s] | macro steps | P1 (1) [kN] | P2 (1) [kN] | P1 (2) [kN] | P2 (2) [kN] "
          "| largest relative difference to the fine run |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for text in args.steps.split(","):
        simulation = {"approach_step": float(text), "solver": args.solver,
                      "check_step": not args.unchecked}
        scenario = load_scenario(vehicle=vehicle, simulation=simulation)
        result = simulate(scenario)
        values = peaks(result)
        reference = reference or values
        worst = max(abs(a - b) / abs(b) for a, b in zip(values, reference))
        p1a, p2a, _, p1b, p2b, _ = (v / 1e3 for v in values)
        print(f"| {float(text):g} | {len(result.time) - 1:,} | {p1a:.6f} | {p2a:.6f} | {p1b:.6f} "
              f"| {p2b:.6f} | {worst:.2g} |")


if __name__ == "__main__":
    main()
