"""Write tests/data/defaults_reference.json: results of the default scenarios computed with the
code of main before the structural joint, per-sleeper values and track loads (issue 14);
tests/solvers/test_structural_joint.py checks that the defaults still give them at 1e-12.

The stored file was written with main at 4f2ba95 (after restructure11), from an export of that
commit, so that no code of this branch took part::

    git archive 4f2ba95 | tar -x -C /tmp/mainsrc && mkdir /tmp/mainsrc/pkgs &&
    ln -s ../master /tmp/mainsrc/pkgs/railjoint && mkdir -p /tmp/mainsrc/tests/data &&
    cp tests/data/make_defaults_reference.py /tmp/mainsrc/tests/data/ && cd /tmp/mainsrc &&
    PYTHONPATH=pkgs:fmus/track:fmus/contact:fmus/vehicle python tests/data/make_defaults_reference.py

(the file it writes, /tmp/mainsrc/tests/data/defaults_reference.json, is copied here).
"""
import json
from pathlib import Path


from railjoint import scenario
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import master as cosim
from railjoint.tools import build
from railjoint_track.model import TrackModel

SHORT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]
MODELS = {
    "track": ['track.model="euler-bernoulli"', "track.layers=2"],
    "track_timoshenko": ['track.model="timoshenko"', "track.layers=2"],
    "track_ballast": ['track.model="euler-bernoulli"', "track.layers=3"],
    "track_timoshenko_ballast": ['track.model="timoshenko"', "track.layers=3"],
    "track_pad_width": ["track.pad_width=0.15"],
}
COLUMNS = ("F1", "F2", "zw1", "zw2", "zr1", "zr2", "z_rail_mon", "a_rail_mon", "z_sleeper_mon",
           "a_sleeper_mon")


def reference() -> dict:
    out = {}
    for name, choice in MODELS.items():
        s = scenario.load(None, SHORT + choice)
        track = TrackModel(scenario.track_parameters(s))
        track.set_static((26.5, 24.7), (1.0e5, 1.0e5))
        run = monolithic.run(s)
        out[name] = {"overrides": SHORT + choice,
                     "static_u": track.state[0].tolist(),
                     "columns": {c: run.columns[c][::25].tolist() for c in COLUMNS}}
    # the co-simulation of the default track FMU (iterative coupling)
    s = scenario.load(None, SHORT)
    run = cosim.run(s, build.ensure_fmus(Path(".cache") / "reference-fmus"), progress=False)
    out["cosim_track"] = {"overrides": SHORT,
                          "columns": {c: run.columns[c][::25].tolist() for c in COLUMNS}}
    return out


if __name__ == "__main__":
    path = Path(__file__).with_name("defaults_reference.json")
    path.write_text(json.dumps(reference()) + "\n")
    print(f"wrote {path}")
