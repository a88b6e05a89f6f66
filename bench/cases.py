"""One benchmark case, run in a fresh process against whichever railjoint tree is on sys.path.

    python bench/cases.py CASE [--elements N] [--layers L] [--beam B] [--steps N]

prints one JSON line ``{"case", "seconds", "per_step_us", ...}``.  :mod:`bench.compare` runs it
with ``PYTHONPATH`` pointing at an exported commit or at the working tree, so the same driver
times both; it imports the tree's modules by their current names (``railjoint.solvers.cosim.master``,
...) or, for an older commit, the names it had (``railjoint.solvers.cosim``, ``master.cosim``).

Cases (the solver time is the solver's own ``RunResult.wall_time``: FMU loading and static
start included, imports and writing results not):

- ``monolithic``, ``cosim``: the default scenario with the given track options;
- ``track-step``: ``TrackModel.step`` per call, wheels moving at the default speed and step
  (the rows of ``K_eff^-1`` are refreshed at every element change, as in a run);
- ``vehicle-step``: ``VehicleModel.step`` per call;
- ``command``: the whole ``railjoint run --quiet`` command in a subprocess, and its solver time
  (from ``summary.json``): ``seconds`` is the command minus the solver;
- ``first-dostep``: the track FMU alone in libcosim (a host that has not imported
  ``railjoint_track``; the FMU's resources unpack into a fresh folder): the first ``step``
  (which runs the FMU's first ``doStep``) after initialization, with whatever kernel cache
  exists (the caller warms it first).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def modules():
    """``(scenario, cosim, monolithic, build)`` of the tree on sys.path (``cosim``: the module
    with ``run``)."""
    try:
        from railjoint import scenario
        from railjoint.solvers import monolithic
        from railjoint.tools import build
    except ImportError:  # before the restructure
        from master import build, cosim, monolithic, scenario
        return scenario, cosim, monolithic, build
    try:
        from railjoint.solvers.cosim import master as cosim
    except ImportError:  # before master/solvers/cosim/ became a package
        from railjoint.solvers import cosim
    return scenario, cosim, monolithic, build


def overrides(args) -> list[str]:
    chosen = [f"track.elements_per_bay={args.elements}", f"track.layers={args.layers}",
              f'track.model="{args.beam}"']
    if args.duration:
        chosen.append(f"simulation.duration={args.duration}")
    return chosen


def solver_case(args) -> dict:
    scenario, cosim, monolithic, build = modules()
    s = scenario.load(None, overrides(args))
    if args.case == "monolithic":
        result = monolithic.run(s, progress=False)
    else:
        fmus = build.ensure_fmus()
        result = cosim.run(s, fmus, progress=False)
    steps = len(result.iterations)
    return {"seconds": result.wall_time, "per_step_us": result.wall_time / steps * 1e6,
            "steps": steps, "iterations": float(result.iterations.mean()),
            "F1_max": float(max(result.columns["F1"]))}


def track_step_case(args) -> dict:
    from railjoint_track import TrackModel, TrackParameters  # both trees export them here
    model = TrackModel(TrackParameters(elements_per_bay=args.elements, layers=args.layers,
                                       beam=args.beam))
    h, speed, x = 2e-5, 27.7778, 11.7
    model.set_static((x, x - 1.8), (1.1e5, 1.1e5))
    model.step(h, (x, x - 1.8), (1.1e5, 1.1e5))  # compile, factorize
    started = time.thread_time()
    for n in range(args.steps):
        x1 = x + speed * h * n
        model.step(h, (x1, x1 - 1.8), (1.1e5, 1.1e5))
    seconds = time.thread_time() - started
    return {"seconds": seconds, "per_step_us": seconds / args.steps * 1e6}


def vehicle_step_case(args) -> dict:
    from railjoint_vehicle.vehicle import VehicleModel, VehicleParameters
    model = VehicleModel(VehicleParameters())
    model.set_static((1e-3, 1e-3), (1.1e5, 1.1e5))
    model.step(2e-5, (1.1e5, 1.1e5))
    started = time.thread_time()
    for _ in range(args.steps):
        model.step(2e-5, (1.1e5, 1.1e5))
    seconds = time.thread_time() - started
    return {"seconds": seconds, "per_step_us": seconds / args.steps * 1e6}


def command_case(args) -> dict:
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", modules()[0].__name__.split(".")[0], "run", "--quiet",
                   "--out", out, "--solver", args.solver]
        for item in overrides(args):
            command += ["--set", item]
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, text=True)
        total = time.perf_counter() - started
        solver = json.loads((Path(out) / "summary.json").read_text())["wall_time_s"]
    return {"seconds": total - solver, "total": total, "solver": solver}


def first_dostep_case(args) -> dict:
    """The track FMU's first step in libcosim (its own process: nothing imported before)."""
    _, _, _, build = modules()
    fmu = build.ensure_fmus()["track"]
    script = (
        "import sys, time, json\n"
        "from libcosimpy.CosimExecution import CosimExecution\n"
        "from libcosimpy.CosimLogging import CosimLogLevel, log_output_level\n"
        "from libcosimpy.CosimSlave import CosimLocalSlave\n"
        "log_output_level(CosimLogLevel.ERROR)\n"
        "execution = CosimExecution.from_step_size(step_size=20000)\n"
        "index = execution.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[1], instance_name='track'))\n"
        "refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}\n"
        "execution.real_initial_value(index, refs['initial_F1'], 1.1e5)\n"
        "execution.real_initial_value(index, refs['initial_F2'], 1.1e5)\n"
        "execution.real_initial_value(index, refs['F1'], 1.1e5)\n"
        "execution.real_initial_value(index, refs['F2'], 1.1e5)\n"
        "started = time.perf_counter()\n"
        "assert execution.step(1)\n"
        "first = time.perf_counter() - started\n"
        "started = time.perf_counter()\n"
        "assert execution.step(100)\n"
        "print(json.dumps({'first': first, 'next': (time.perf_counter() - started) / 100}), flush=True)\n"
        # the execution (and with it the FMU instance) freed before the interpreter's exit: left
        # to the interpreter's teardown, about 1 run in 40 aborted there (measured; with this, 0
        # in 70)
        "del execution\n")
    done = subprocess.run([sys.executable, "-c", script, str(fmu)], check=True,
                          capture_output=True, text=True, env=os.environ)
    values = json.loads(done.stdout.strip().splitlines()[-1])
    return {"seconds": values["first"], "next_step_us": values["next"] * 1e6}


CASES = {"monolithic": solver_case, "cosim": solver_case, "track-step": track_step_case,
         "vehicle-step": vehicle_step_case, "command": command_case,
         "first-dostep": first_dostep_case}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case", choices=CASES)
    parser.add_argument("--elements", type=int, default=4)
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument("--beam", default="euler-bernoulli")
    parser.add_argument("--duration", type=float)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--solver", default="monolithic", help="of the command case")
    args = parser.parse_args(argv)
    result = {"case": args.case, **CASES[args.case](args)}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
