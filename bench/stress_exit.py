"""Stress the process exit: run the default scenario N times as separate processes.

Issue 12 ("a crash at process exit"): whole ``railjoint run`` processes sometimes aborted after
writing their results (exit 134, glibc "corrupted double-linked list"), because pythonfmu 0.7.0's
global ``std::shared_ptr<PyState>`` of a library still loaded at ``exit()`` was torn down twice
(see ``railjoint.solvers.cosim.slave.release_interpreter_state``).  This script runs ``railjoint run --quiet``
``-n`` times (default 200), ``--jobs`` at a time (default 2), each into its own result folder,
and counts the exit codes and the result folders that are complete (``timeseries.csv`` with
``steps + 1`` rows, ``summary.json`` with both wheels' peaks, ``contact_force.png``, and no
staging folder left).  Not a timed test: the default 200 runs take about 15-30 min on 2 cores.

    python bench/stress_exit.py [-n 200] [--jobs 2] [--out DIR] [--set KEY=VALUE ...]

Exits 0 when every run exited 0 with a complete result folder, 1 otherwise.  The FMUs come from
the build cache (``$RAILJOINT_CACHE``); the first run builds them if needed, before the others
start.  ``--command`` runs another ``railjoint`` executable (e.g. an older checkout's).
"""
import argparse
import collections
import json
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

RESULT_FILES = ("timeseries.csv", "summary.json", "contact_force.png")


def railjoint_command() -> list[str]:
    """The ``railjoint`` console script of this interpreter's environment."""
    script = Path(sys.executable).parent / "railjoint"
    found = str(script) if script.exists() else shutil.which("railjoint")
    if not found:
        sys.exit("stress_exit: no railjoint executable beside this Python or on PATH")
    return [found]


def incomplete(folder: Path) -> str | None:
    """Why ``folder`` is not one complete run's results, or None."""
    missing = [name for name in RESULT_FILES if not (folder / name).is_file()]
    if missing:
        return "missing " + ", ".join(missing)
    leftovers = [p.name for p in folder.parent.glob(f".{folder.name}.partial-*")]
    if leftovers:
        return "staging folder left: " + ", ".join(leftovers)
    try:
        summary = json.loads((folder / "summary.json").read_text())
        wheels = summary["wheels"]
        steps = summary["steps"]
    except (OSError, ValueError, KeyError) as error:
        return f"summary.json unreadable: {error!r}"
    if len(wheels) != 2 or any(w.get("P1") is None or w.get("P2") is None for w in wheels):
        return "summary.json lacks the peaks of both wheels"
    with open(folder / "timeseries.csv") as file:
        rows = sum(1 for _ in file) - 1  # header
    if rows != steps + 1:
        return f"timeseries.csv has {rows} rows, summary.json says {steps} steps"
    if (folder / "contact_force.png").stat().st_size == 0:
        return "contact_force.png is empty"
    return None


def one_run(command: list[str], out: Path, index: int, overrides: list[str]) -> dict:
    folder = out / f"run_{index:04d}"
    args = command + ["run", "--quiet", "--out", str(folder)]
    for item in overrides:
        args += ["--set", item]
    started = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, errors="replace")
    problem = incomplete(folder)
    return {"index": index, "returncode": proc.returncode, "incomplete": problem,
            "wall_time": time.perf_counter() - started,
            "stderr_tail": proc.stderr.strip().splitlines()[-3:]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=200, help="number of runs (default 200)")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    parser.add_argument("--out", help="folder for the runs' results (default: a temporary "
                                      "folder, removed at the end)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="scenario override passed to every run")
    parser.add_argument("--command", help="the railjoint executable (default: this environment's)")
    parser.add_argument("--report", help="write the per-run records as JSON here")
    args = parser.parse_args(argv)
    command = [args.command] if args.command else railjoint_command()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="railjoint_stress_"))
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    records = [one_run(command, out, 0, args.set)]  # builds the FMUs if the cache lacks them
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(one_run, command, out, i, args.set) for i in range(1, args.n)]
        for done, future in enumerate(futures, start=2):
            records.append(future.result())
            if done % 20 == 0 or done == args.n:
                print(f"{done}/{args.n} runs, exit codes so far "
                      f"{dict(collections.Counter(r['returncode'] for r in records))}", flush=True)
    codes = collections.Counter(r["returncode"] for r in records)
    good = sum(1 for r in records if r["returncode"] == 0 and r["incomplete"] is None)
    print(f"stress_exit: {good}/{len(records)} runs exited 0 with complete results "
          f"({time.perf_counter() - started:.0f} s, {args.jobs} at a time); exit codes: "
          + ", ".join(f"{code}: {count}" for code, count in sorted(codes.items())))
    for r in records:
        if r["returncode"] != 0 or r["incomplete"]:
            print(f"  run {r['index']}: exit {r['returncode']}, "
                  f"{r['incomplete'] or 'results complete'}; stderr: {' | '.join(r['stderr_tail'])}")
    if args.report:
        Path(args.report).write_text(json.dumps(records, indent=1) + "\n")
    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0 if good == len(records) else 1


if __name__ == "__main__":
    sys.exit(main())
