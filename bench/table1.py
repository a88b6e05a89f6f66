"""Running time against mesh density, after Grossoni et al. (2015) Table 1.

For ``elements_per_bay`` = 1..7 the default scenario runs once as the iterative FMU
co-simulation and once monolithic (each timed as a whole run, FMU loading included, best of
``--repeat``), then once more as an instrumented co-simulation at ``--breakdown-elements`` that
splits the time of a macro step into its FMI calls: the master's ``timer`` hook
(:func:`railjoint.solvers.cosim.master.run`) wraps each FMI function of the loop and the loop
once, before it starts, in this script's timers (``time.perf_counter_ns``).  The physics per
call beside it is timed on the models directly (``bench/cases.py`` track-step, vehicle-step).

    python bench/table1.py [--elements 1-7] [--repeat 3] [--duration S] [--out docs/benchmarks.md]
"""
import argparse
import os
import platform
import sys
import time
from pathlib import Path

import fmpy
import numba
import numpy as np
import pythonfmu
import scipy
from compare import kept_block  # bench/compare.py, beside this script

from cases import track_step_case, vehicle_step_case  # bench/cases.py, beside this script

from railjoint import scenario
from railjoint.results import summary as results
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import master as cosim
from railjoint.tools import build
from railjoint_track.mesh import TrackMesh

#: Grossoni et al. (2015) Table 1, running time [s] per elements per bay; only the values the
#: brief of issue 4 states for certain (the others are not reproduced here).
PAPER_SECONDS = {1: 75.5, 4: 728.0, 7: 2315.1}

def machine() -> list[str]:
    """CPU, cores and the versions that matter, one line each."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "unknown"
    return [f"CPU: {cpu}", f"cores: {os.cpu_count()}",
            f"Python {platform.python_version()} ({platform.system()} {platform.machine()})",
            f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}, "
            f"fmpy {fmpy.__version__}, pythonfmu {pythonfmu.__version__}"]


def parse_elements(text: str) -> list[int]:
    """``"1-7"``, ``"4"`` or ``"1,4,7"`` as a sorted list of elements per bay."""
    chosen = set()
    for part in text.split(","):
        first, _, last = part.partition("-")
        chosen.update(range(int(first), int(last or first) + 1))
    if not chosen or min(chosen) < 1:
        raise ValueError(f"elements per bay must be >= 1, got {text!r}")
    return sorted(chosen)


def load(elements: int, duration) -> dict:
    overrides = [f"track.elements_per_bay={elements}"]
    if duration is not None:
        overrides.append(f"simulation.duration={duration}")
    return scenario.load(None, overrides)


def best_run(run, repeat: int):
    """``(best wall time [s], result of the last run)`` of ``run()`` over ``repeat`` runs."""
    best, result = float("inf"), None
    for _ in range(repeat):
        started = time.perf_counter()
        result = run()
        best = min(best, time.perf_counter() - started)
    return best, result


def measure(elements: int, fmus: dict, repeat: int, duration) -> dict:
    s = load(elements, duration)
    cosim_time, co = best_run(lambda: cosim.run(s, fmus, progress=False), repeat)
    mono_time, mono = best_run(lambda: monolithic.run(s), repeat)
    summaries = [results.summarize(r, s) for r in (co, mono)]
    steps = summaries[0]["steps"]
    return {
        "elements": elements,
        "dofs": TrackMesh(scenario.track_parameters(s)).size,
        "steps": steps,
        "cosim": cosim_time, "monolithic": mono_time,
        "iterations": (float(co.iterations.mean()), int(co.iterations.max())),
        "summaries": summaries,
    }


def max_force(summary: dict) -> float:
    return max(w["max_force"] for w in summary["wheels"])


# ---------------------------------------------------------------------------------------------
# Per-macro-step breakdown

class Timers:
    """Accumulated nanoseconds and call counts per label."""

    def __init__(self):
        self.ns, self.calls = {}, {}

    def wrap(self, function, label):
        ns, calls = self.ns, self.calls
        ns.setdefault(label, 0)
        calls.setdefault(label, 0)
        clock = time.perf_counter_ns

        def timed(*args):
            start = clock()
            result = function(*args)
            ns[label] += clock() - start
            calls[label] += 1
            return result
        return timed


def _timer_overhead_ns(timers_class=Timers, samples=200_000) -> float:
    """What one timed call costs beyond the call itself [ns] (subtracted from the bookkeeping)."""
    def nothing(*args):
        return None
    wrapped = timers_class().wrap(nothing, "x")
    clock = time.perf_counter_ns
    best = float("inf")
    for _ in range(3):
        start = clock()
        for _ in range(samples):
            nothing(1, 2)
        plain = clock() - start
        start = clock()
        for _ in range(samples):
            wrapped(1, 2)
        best = min(best, (clock() - start - plain) / samples)
    return best


def breakdown(elements: int, fmus: dict, duration) -> dict:
    """One instrumented co-simulation (the master's ``timer`` hook): per-macro-step microseconds
    by FMI call; the physics per call (:mod:`cases`); an uninstrumented run's solver time."""
    s = load(elements, duration)
    plain = cosim.run(s, fmus, progress=False)
    timers = Timers()
    started = time.perf_counter()
    result = cosim.run(s, fmus, progress=False, timer=timers)
    total = time.perf_counter() - started
    steps = len(result.iterations)
    models = argparse.Namespace(elements=elements, layers=2, beam="euler-bernoulli", steps=5000)
    return {"elements": elements, "steps": steps, "wall": total,
            "plain_us": plain.wall_time / steps * 1e6,
            "iterations": float(result.iterations.mean()),
            "physics_us": {"track": track_step_case(models)["per_step_us"],
                           "vehicle": vehicle_step_case(models)["per_step_us"]},
            "ns": timers.ns, "calls": timers.calls, "overhead_ns": _timer_overhead_ns()}


#: Breakdown rows: label, the timer labels summed into it.
GROUPS = (
    ("vehicle doStep", ("vehicle DoStep",)),
    ("track doStep", ("track DoStep",)),
    ("contact setReal + getReal (evaluates the contact)", ("contact SetReal", "contact GetReal")),
    ("vehicle, track setReal + getReal", ("vehicle SetReal", "vehicle GetReal",
                                          "track SetReal", "track GetReal")),
    ("state save + restore + free", tuple(f"{kind} {call}" for kind in ("vehicle", "track")
                                          for call in ("GetFMUstate", "SetFMUstate", "FreeFMUstate"))),
)


def breakdown_rows(b: dict) -> list[tuple[str, float, float]]:
    """``(label, us per macro step, calls per macro step)``, the master's share last."""
    ns, calls, steps = b["ns"], b["calls"], b["steps"]
    rows, fmi_ns, fmi_calls = [], 0, 0
    for label, keys in GROUPS:
        group_ns = sum(ns.get(k, 0) for k in keys)
        group_calls = sum(calls.get(k, 0) for k in keys)
        fmi_ns += group_ns
        fmi_calls += group_calls
        rows.append((label, group_ns / steps / 1e3, group_calls / steps))
        kind = label.split()[0]
        if label.endswith("doStep"):
            rows.append((f"- {kind} physics per call (bench/cases.py {kind}-step)",
                         b["physics_us"][kind], float("nan")))
    # every timed call inflates the loop's time by the timer's own overhead: take it out
    overhead = b["overhead_ns"] * fmi_calls
    rows.append(("master bookkeeping (coupling loop outside the FMI calls)",
                 (ns["loop"] - fmi_ns - overhead) / steps / 1e3, float("nan")))
    rows.append(("total coupling loop (timer overhead removed)",
                 (ns["loop"] - overhead) / steps / 1e3, float("nan")))
    return rows


# ---------------------------------------------------------------------------------------------
# Report

def _seconds(value) -> str:
    return "n/a" if value is None else f"{value:g}"


def report(rows: list[dict], b: dict | None, args, machine_lines: list[str]) -> str:
    command = f"python bench/table1.py --elements {args.elements} --repeat {args.repeat}"
    if args.duration is not None:
        command += f" --duration {args.duration}"
    lines = ["# Benchmarks", "", f"Generated by `{command}`.", "", "## Machine", ""]
    lines += [f"- {line}" for line in machine_lines]
    first = rows[0]
    duration = first["steps"] * load(first["elements"], args.duration)["simulation"]["step"]
    lines += ["", "## Running time against elements per sleeper bay", "",
              f"Default scenario, {duration:g} s simulated, {first['steps']} macro steps; wall "
              f"time of a whole run (FMU loading included), best of {args.repeat}. Paper: "
              "Grossoni et al. (2015) Table 1 (n/a: not reproduced here).", "",
              "| elements per bay | track DOFs | co-simulation [s] | co-sim steps/s "
              "| coupling iterations mean / max | monolithic [s] | monolithic steps/s "
              "| max force co-sim / monolithic [kN] | paper [s] |",
              "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        co, mono = r["summaries"]
        lines.append(
            f"| {r['elements']} | {r['dofs']} | {r['cosim']:.2f} | {r['steps'] / r['cosim']:,.0f} "
            f"| {r['iterations'][0]:.2f} / {r['iterations'][1]} | {r['monolithic']:.2f} "
            f"| {r['steps'] / r['monolithic']:,.0f} "
            f"| {max_force(co) / 1e3:.3f} / {max_force(mono) / 1e3:.3f} "
            f"| {_seconds(PAPER_SECONDS.get(r['elements']))} |")
    by_elements = {r["elements"]: r for r in rows}
    if 1 in by_elements and 7 in by_elements:
        growth = by_elements[7]["cosim"] / by_elements[1]["cosim"]
        lines += ["", f"Co-simulation time growth from 1 to 7 elements per bay: {growth:.2f}x "
                      f"(monolithic {by_elements[7]['monolithic'] / by_elements[1]['monolithic']:.2f}x; "
                      f"paper {PAPER_SECONDS[7] / PAPER_SECONDS[1]:.1f}x)."]
    if 4 in by_elements:
        four = by_elements[4]
        targets = [("iterative co-simulation, 4 elements per bay", four["cosim"], 4.0, "s"),
                   ("monolithic, 4 elements per bay", four["monolithic"], 1.0, "s")]
        if 1 in by_elements and 7 in by_elements:
            targets.append(("co-simulation growth 1 -> 7 elements per bay", growth, 1.5, "x"))
        lines += ["", f"At 4 elements per bay the co-simulation takes {four['cosim']:.2f} s and the "
                      f"monolithic solver {four['monolithic']:.2f} s: {PAPER_SECONDS[4] / four['cosim']:,.0f} "
                      f"and {PAPER_SECONDS[4] / four['monolithic']:,.0f} times less than the paper's "
                      f"{PAPER_SECONDS[4]:g} s (the paper's machine and code differ: a scale, "
                      "not a like-for-like comparison)."]
        lines += ["", "Targets (issue 4); wall times on this VM vary by 10-20 % between identical "
                      "runs, so a value within that of its target is at the edge:", "",
                  "| target | measured | limit | status |", "| --- | ---: | ---: | --- |"]
        for label, value, limit, unit in targets:
            lines.append(f"| {label} | {value:.2f} {unit} | {limit:g} {unit} | "
                         f"{'met' if value <= limit else 'missed'} |")
    lines += ["", "Peaks of the leading (1) and trailing (2) wheel, co-simulation / monolithic [kN]:", "",
              "| elements per bay | P1 (1) | P2 (1) | P1 (2) | P2 (2) |",
              "| ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        cells = []
        for wheel in (0, 1):
            for key in ("P1", "P2"):
                pair = [s["wheels"][wheel][key] for s in r["summaries"]]
                cells.append(" / ".join("n/a" if p is None else f"{p / 1e3:.3f}" for p in pair))
        lines.append(f"| {r['elements']} | " + " | ".join(cells) + " |")
    if b is not None:
        lines += ["", f"## Co-simulation macro step at {b['elements']} elements per bay", "",
                  f"One instrumented run ({b['steps']} macro steps, {b['iterations']:.2f} coupling "
                  f"iterations per step, {b['wall']:.2f} s with the timers; {b['plain_us']:.1f} us "
                  "per macro step without them, the whole solver). Each FMI call the master makes "
                  "is timed through the master's timer hook, around the ctypes function, so a row "
                  "includes the pythonfmu C++/Python crossing and the slave's Python code; the "
                  "physics rows time the models' step alone. The timers' own "
                  f"cost ({b['overhead_ns']:.0f} ns a call, calibrated) is removed from the "
                  "master's share.", "",
                  "| part | us per macro step | calls per macro step |", "| --- | ---: | ---: |"]
        for label, us, calls in breakdown_rows(b):
            calls_text = "" if calls != calls else f"{calls:.2f}"
            lines.append(f"| {label} | {us:.1f} | {calls_text} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", default="1-7",
                        help="elements per bay: a range 1-7, a list 1,4,7 or one number")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case, the best counts")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default: scenario's)")
    parser.add_argument("--breakdown-elements", type=int, default=4,
                        help="elements per bay of the instrumented run (0: none)")
    parser.add_argument("--out", default="docs/benchmarks.md", help="Markdown report to write")
    parser.add_argument("--fmu-dir", help="FMU folder (default: the build cache)")
    args = parser.parse_args(argv)
    try:
        elements = parse_elements(args.elements)
    except ValueError:
        parser.error(f"--elements: expected e.g. 1-7, 1,4,7 or 4, got {args.elements!r}")
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")

    if args.fmu_dir:
        fmus = {k: Path(args.fmu_dir) / f"Railjoint{k.capitalize()}.fmu" for k in cosim.KINDS}
    else:
        fmus = build.ensure_fmus()
    machine_lines = machine()
    print("\n".join(machine_lines))
    rows = []
    for count in elements:
        row = measure(count, fmus, args.repeat, args.duration)
        rows.append(row)
        print(f"{count} elements/bay ({row['dofs']} DOFs): co-simulation {row['cosim']:.3f} s "
              f"({row['iterations'][0]:.3f} iterations/step), monolithic {row['monolithic']:.3f} s",
              flush=True)
    b = breakdown(args.breakdown_elements, fmus, args.duration) if args.breakdown_elements else None
    text = report(rows, b, args, machine_lines)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    kept = kept_block(out)  # bench/compare.py's block (a baseline timed in the same run) stays
    out.write_text(text + ("\n" + kept if kept else ""))
    print(text)
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
