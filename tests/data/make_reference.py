"""Reference results of a given commit for tests/test_reference.py.

    python tests/data/make_reference.py --commit REV [--out tests/data/reference.json]

exports ``REV`` (``git archive``, as ``bench/compare.py`` does), runs this script again in a
fresh process with that tree's packages first on ``PYTHONPATH`` (``--here``: with whatever is
importable, the working tree), and writes, for every case of :data:`CASES` and both solvers:
per wheel P1, P2 and the largest contact force (the run's summary), the contact forces F1 and F2
every 100 steps, the Newton or coupling iteration total, and the commit and command that made
them.  Cases: the four track models on the joint passage of ``tests/test_track_models.py``
(3000 steps), and the default scenario (35000 steps) on the default track.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]
MODELS = {
    "track": ['track.model="euler-bernoulli"', "track.layers=2"],
    "track_timoshenko": ['track.model="timoshenko"', "track.layers=2"],
    "track_ballast": ['track.model="euler-bernoulli"', "track.layers=3"],
    "track_timoshenko_ballast": ['track.model="timoshenko"', "track.layers=3"],
}
#: case name -> scenario overrides
CASES = {**{f"{name}-passage": SHORT + choice for name, choice in MODELS.items()},
         "track-default": []}
SOLVERS = ("monolithic", "cosim")
#: every this many steps a force sample
STRIDE = 100


def run_all() -> dict:
    """Every case with both solvers, with the packages on sys.path."""
    from railjoint import scenario
    from railjoint.results import summary as summaries
    from railjoint.solvers import monolithic
    from railjoint.solvers.cosim import master as cosim
    from railjoint.tools import build

    fmus = build.ensure_fmus()
    out = {}
    for name, overrides in CASES.items():
        for solver in SOLVERS:
            s = scenario.load(None, overrides + [f'simulation.solver="{solver}"'])
            result = (monolithic.run(s, progress=False) if solver == "monolithic"
                      else cosim.run(s, fmus, progress=False))
            summary = summaries.summarize(result, s)
            out[f"{name}/{solver}"] = {
                "overrides": overrides,
                "wheels": [{key: wheel.get(key) for key in ("P1", "P2", "max_force")}
                           for wheel in summary["wheels"]],
                "F1": result.columns["F1"][::STRIDE].tolist(),
                "F2": result.columns["F2"][::STRIDE].tolist(),
                "iterations": int(result.iterations.sum()),
                "steps": len(result.iterations),
            }
            print(f"{name}/{solver}: done", file=sys.stderr, flush=True)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commit", help="the reference commit (exported and run)")
    parser.add_argument("--here", action="store_true", help="run with the importable packages")
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "reference.json"))
    args = parser.parse_args(argv)
    if args.here:
        Path(args.out).write_text(json.dumps({"cases": run_all()}))
        return 0
    if not args.commit:
        parser.error("give --commit REV (or --here)")
    sys.path.insert(0, str(ROOT / "bench"))
    from compare import export

    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", args.commit], check=True,
                            capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="railjoint-reference-") as tmp:
        site = export(commit, Path(tmp))
        partial = Path(tmp) / "reference.json"
        env = dict(os.environ, PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1")
        subprocess.run([sys.executable, __file__, "--here", "--out", str(partial)], check=True,
                       cwd=site.parent / "tree", env=env)
        cases = json.loads(partial.read_text())["cases"]
    reference = {"commit": commit,
                 "command": f"python tests/data/make_reference.py --commit {args.commit}",
                 "stride": STRIDE, "cases": cases}
    Path(args.out).write_text(json.dumps(reference, indent=1) + "\n")
    print(f"written {args.out} from {commit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
