"""What ``railjoint run`` imports: each command loads what it uses, nothing of the other commands.

The command runs in a fresh process (``railjoint.cli.main``, what ``railjoint run`` calls), which
then prints its ``sys.modules``.
"""
import json
import subprocess
import sys

import pytest

SHORT = ["--set", "vehicle.start_position=26.5", "--set", "simulation.duration=0.01", "--quiet"]
#: Loaded by none of the ``run`` commands: the verification suite (scipy.optimize), the studies
#: and sweeps (multiprocessing pools, Dask), the FMU tools, pyplot, pandas, scipy.signal.
NEVER_IN_RUN = ("railjoint.verify", "railjoint.batch.studies", "railjoint.batch.sweep", "railjoint.formulas",
                "railjoint.tools.fmucheck", "railjoint.tools.ssp", "railjoint.tools.hosts",
                "scipy.optimize", "scipy.signal", "dask", "distributed", "pandas", "matplotlib.pyplot",
                "concurrent.futures.process")


def modules_after(arguments: list[str]) -> set[str]:
    """``sys.modules`` of a fresh process after ``railjoint.cli.main(arguments)`` returned 0."""
    code = ("import json, sys; from railjoint import cli; code = cli.main(sys.argv[1:]); "
            "print(json.dumps({'code': code, 'modules': sorted(sys.modules)}))")
    done = subprocess.run([sys.executable, "-c", code, *arguments], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    answer = json.loads(done.stdout.strip().splitlines()[-1])
    assert answer["code"] == 0
    return set(answer["modules"])


def loaded(modules: set[str], names) -> list[str]:
    """Those of ``names`` in ``modules``, a package counting with any of its submodules."""
    return sorted(n for n in names if n in modules or any(m.startswith(n + ".") for m in modules))


def test_monolithic_run_imports_neither_other_commands_nor_fmi(tmp_path):
    modules = modules_after(["run", *SHORT, "--solver", "monolithic", "--out", str(tmp_path / "run")])
    assert loaded(modules, NEVER_IN_RUN) == []
    assert loaded(modules, ("fmpy", "pythonfmu", "railjoint.solvers.cosim.master",
                            "railjoint.solvers.cosim.slave", "railjoint.tools")) == []
    assert {"railjoint.solvers.monolithic", "railjoint.results.figure", "matplotlib.figure"} <= modules
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "contact_force.png", "summary.json", "timeseries.csv"]


@pytest.mark.needs_fmus
def test_cosim_run_imports_none_of_the_other_commands(tmp_path, fmus):
    fmu_dir = str(next(iter(fmus.values())).parent)
    modules = modules_after(["run", *SHORT, "--fmu-dir", fmu_dir, "--out", str(tmp_path / "run")])
    assert loaded(modules, NEVER_IN_RUN) == []
    assert {"railjoint.solvers.cosim.master", "fmpy"} <= modules


def test_the_command_line_module_is_light():
    """``import railjoint.cli`` (what ``railjoint --help`` and every command pay first) loads no
    scenario machinery: no numba, scipy, matplotlib, fmpy, and no track package."""
    code = "import sys, railjoint.cli; print(' '.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    modules = set(done.stdout.split())
    assert loaded(modules, ("numba", "scipy", "matplotlib", "fmpy", "pythonfmu", "railjoint_track",
                            "railjoint.scenario", "railjoint.verify", "railjoint.batch.studies")) == []


def test_study_names_of_the_command_line_are_the_studies():
    from railjoint.batch import STUDY_NAMES, studies
    assert tuple(studies.STUDIES) == STUDY_NAMES


def test_the_process_command_freezes_its_objects_at_the_end_and_a_call_does_not():
    """``main()`` as the process's command (no ``argv``: ``railjoint ...``, ``python -m
    railjoint``) ends with ``gc.freeze`` (the exit then skips traversing the modules' objects);
    ``main(argv)`` in a caller's process leaves its garbage collector alone."""
    start = "import gc, sys; from railjoint import cli; before = gc.get_freeze_count(); "
    end = "; print(code, before, gc.get_freeze_count())"
    counts = {}
    for how, call in (("command", "sys.argv[1:] = ['fmu-env']; code = cli.main()"),
                      ("call", "code = cli.main(['fmu-env'])")):
        done = subprocess.run([sys.executable, "-c", start + call + end], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        counts[how] = [int(v) for v in done.stdout.split()[-3:]]
    assert counts["command"][0] == 0 and counts["command"][2] > counts["command"][1] == 0
    assert counts["call"] == [0, 0, 0]
