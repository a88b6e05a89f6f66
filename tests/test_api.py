"""The public API (``import railjoint``, docs/api.md): light import, scenarios, simulate, results."""
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import railjoint
from railjoint import cli, scenario
from railjoint.tools import build

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"vehicle": {"start_position": 26.5}, "simulation": {"duration": 0.04}}
HEAVY = ("fmpy", "scipy", "numba", "matplotlib", "numpy", "pythonfmu", "tqdm")


def test_import_railjoint_loads_nothing_heavy():
    """After ``import railjoint`` none of the heavy libraries is loaded, and of railjoint only the
    package and its error module: the import costs the standard library's ``errors`` module, a
    deterministic stand-in for the 0.5 s bound (measured: ``python -X importtime -c 'import
    railjoint'``, see the report)."""
    code = ("import sys; before = set(sys.modules); import railjoint; "
            "print(' '.join(sorted(set(sys.modules) - before)))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(done.stdout.split())
    assert not loaded & {m for m in HEAVY}, loaded
    assert {m for m in loaded if m.startswith("railjoint")} == {"railjoint", "railjoint.errors"}


def test_the_monolithic_solver_does_not_load_fmpy():
    code = "import sys, railjoint.solvers.monolithic; print('fmpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_load_scenario_from_none_dict_file_and_sections(tmp_path):
    assert railjoint.load_scenario() == scenario.DEFAULTS
    s = railjoint.load_scenario(joint={"depth": 0.001})
    assert s["joint"] == {**scenario.DEFAULTS["joint"], "depth": 0.001}
    path = tmp_path / "mine.toml"
    path.write_text("[joint]\ndepth = 0.003\nlength = 0.6\n")
    from_file = railjoint.load_scenario(path, joint={"depth": 0.004}, vehicle={"speed": 20.0})
    assert from_file["name"] == "mine"
    assert from_file["joint"]["depth"] == 0.004 and from_file["joint"]["length"] == 0.6
    assert from_file["vehicle"]["speed"] == 20.0
    assert railjoint.load_scenario(from_file) == from_file  # a full scenario is a valid source
    with pytest.raises(railjoint.ScenarioError, match=r"joint.depth must lie in \[0, 0.02\] m"):
        railjoint.load_scenario(joint={"depth": 1.5})
    with pytest.raises(railjoint.ScenarioError, match="unknown key joint.width"):
        railjoint.load_scenario({"joint": {"width": 1.0}})


def test_a_loaded_scenario_refuses_writes_and_a_changed_one_is_validated_again():
    """Joint depth 0.5 m after loading: refused (it ran at 7.1 MN with no warning before)."""
    s = railjoint.load_scenario(simulation={"solver": "monolithic", "check_step": False})
    with pytest.raises(railjoint.ScenarioError, match="read-only"):
        s["joint"]["depth"] = 0.5
    with pytest.raises(railjoint.ScenarioError, match="read-only"):
        s.track = None
    changed = scenario.to_dict(s)
    changed["joint"]["depth"] = 0.5
    with pytest.raises(railjoint.ScenarioError, match=r"joint.depth must lie in \[0, 0.02\] m, got 0.5"):
        railjoint.simulate(changed)
    with pytest.raises(railjoint.ScenarioError, match="joint.depth must lie in"):
        railjoint.load_scenario(s, joint={"depth": 0.5})
    for other in ("default.toml", [("joint", {})], None):
        with pytest.raises(railjoint.ScenarioError, match="railjoint.load_scenario"):
            railjoint.simulate(other)


def test_loading_reads_the_profile_once_and_the_run_never_again(monkeypatch):
    """The measured profile is read by the scenario's resolution, once; the monolithic run (its
    schedule, limits, contact profile) uses the points the scenario holds."""
    import builtins
    import io
    reads = []
    opened = builtins.open

    def counted(path, *args, **kwargs):
        if isinstance(path, (str, Path)):
            reads.append(Path(path).name)
        return opened(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counted)
    monkeypatch.setattr(io, "open", counted)  # what Path.read_text opens with
    s = railjoint.load_scenario(scenario.shipped("measured_joint"),
                                simulation={"solver": "monolithic", "step": 1e-4, "approach_step": 1e-3,
                                            "duration": 0.1}, track={"elements_per_bay": 1},
                                vehicle={"start_position": 24.0})
    assert s.profile is not None and len(s.phases) == 2  # the schedule's switch is the profile's
    railjoint.simulate(s)
    assert reads.count("example_joint_profile.csv") == 1, reads


def test_a_track_error_names_the_scenario_key_it_checked():
    with pytest.raises(railjoint.ScenarioError, match=r"^joint.position = 27.0 m: a structural joint"):
        railjoint.load_scenario(joint={"position": 27.0, "rotational_stiffness": 1e6})
    with pytest.raises(railjoint.ScenarioError, match=r"^track.sleeper index must lie in \[0, 90\]"):
        railjoint.load_scenario(track={"sleeper": [{"index": 91}]})


def test_error_hierarchy_has_one_base_and_the_exit_codes():
    from railjoint import errors
    for cls in (errors.ScenarioError, errors.ContractError, errors.SspError, errors.OptionError):
        assert issubclass(cls, errors.InputError) and cls.exit_code == 2
    for cls in (errors.SlaveError, errors.CouplingError, errors.ContactSolveError,
                errors.HostEnvironmentError):
        assert issubclass(cls, errors.RunError) and cls.exit_code == 1
    assert issubclass(errors.InputError, errors.RailjointError)
    assert issubclass(errors.RunError, errors.RailjointError)
    code = "import sys, railjoint.errors; print(len([m for m in sys.modules if m.startswith('railjoint')]))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "2"  # railjoint and railjoint.errors


def test_simulate_monolithic_gives_arrays_summary_and_a_dataframe():
    s = railjoint.load_scenario(SHORT, simulation={"solver": "monolithic"})
    r = railjoint.simulate(s)
    steps = round(0.04 / s["simulation"]["step"])
    assert r.time.shape == (steps + 1,) and r.columns["F1"].shape == r.time.shape
    assert r.iterations.shape == (steps,)
    assert r.summary["scenario"] == s and r.summary["steps"] == steps
    assert r.summary["wheels"][0]["P1"] == pytest.approx(244.8e3, rel=2e-3)  # docs/api.md
    pandas = pytest.importorskip("pandas")
    df = r.to_dataframe()
    assert isinstance(df, pandas.DataFrame) and df.index.name == "time"
    assert list(df.columns) == [c for c in r.columns if c != "time"]
    assert df["F1"].to_numpy().tolist() == r.columns["F1"].tolist()


def test_simulate_gives_the_p1_of_railjoint_run_to_the_last_digit(tmp_path, fmus, monkeypatch):
    """The API and ``railjoint run`` share :func:`railjoint.simulation.simulate`: the same P1."""
    s = railjoint.load_scenario(SHORT)
    api = railjoint.simulate(s, fmus=fmus)
    out = tmp_path / "run"
    argv = ["run", "--set", "vehicle.start_position=26.5", "--set", "simulation.duration=0.04",
            "--out", str(out), "--fmu-dir", str(next(iter(fmus.values())).parent), "--quiet"]
    assert cli.main(argv) == 0
    written = json.loads((out / "summary.json").read_text())
    assert written["wheels"][0]["P1"] == api.summary["wheels"][0]["P1"]
    assert written["wheels"] == json.loads(json.dumps(api.summary["wheels"]))


def _python_blocks(markdown: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", markdown, flags=re.S)


def test_docs_api_example_runs(tmp_path, fmus, monkeypatch, capsys, share_kernels):
    """docs/api.md's code blocks, run in order in an empty folder; the printed numbers are the
    page's.  The default FMU cache points at the session's FMUs."""
    pytest.importorskip("pandas")
    cache = tmp_path / "cache"
    folder = next(iter(fmus.values())).parent
    (cache / "fmus").mkdir(parents=True)
    (cache / "fmus" / build.source_hash()).symlink_to(folder)
    share_kernels(cache)
    monkeypatch.setenv("RAILJOINT_CACHE", str(cache))
    monkeypatch.chdir(tmp_path)
    text = (ROOT / "docs" / "api.md").read_text()
    namespace = {}
    for block in _python_blocks(text):
        exec(compile(block, "docs/api.md", "exec"), namespace)
    printed = capsys.readouterr().out
    assert "P0 = 110.36 kN, P1 = 244.79 kN at 0.28 ms, P2 = 234.29 kN" in printed
    assert "monolithic P1 = 244.79 kN" in printed
    assert "['formulas.csv', 'gmtt0088_p2.png', 'jenkins_p2.png', 'summary.md']" in printed
    assert "joint.depth must lie in [0, 0.02] m, got 1.5" in printed


def test_to_toml_round_trips_quotes_backslashes_and_windows_paths(tmp_path):
    """``to_toml`` escapes strings (tomli-w): a track FMU whose path has quotes, backslashes and
    spaces, as a Windows path has, reads back to the same scenario."""
    odd = tmp_path / 'C:\\Users\\o"brien\\my track \'v2\'.fmu'
    odd.write_bytes(b"")  # validation only asks that the file exists
    s = railjoint.load_scenario(track={"fmu": str(odd)})
    text = railjoint.to_toml(s)
    assert tomllib.loads(text) == s
    path = tmp_path / "again.toml"
    path.write_text(text)
    assert railjoint.load_scenario(path) == s
    windows = dict(scenario.DEFAULTS, track={**scenario.DEFAULTS["track"], "fmu": "C:\\fmus\\\"t\".fmu"})
    assert tomllib.loads(railjoint.to_toml(windows)) == windows


def test_run_study_takes_options_as_keywords(tmp_path):
    folder = railjoint.run_study("formulas", out_dir=tmp_path / "f", speeds=[100])
    assert (folder / "summary.md").is_file()
    with pytest.raises(railjoint.ScenarioError, match="unknown option study.depths"):
        railjoint.run_study("formulas", out_dir=tmp_path / "g", depths=[1])


def test_the_docstring_study_example_runs(tmp_path, monkeypatch):
    """help(railjoint) shows a run_study call; it runs as shown (into results/studies/ here)."""
    line = next(line.strip() for line in railjoint.__doc__.splitlines() if "run_study(" in line)
    monkeypatch.chdir(tmp_path)
    exec(line, {"railjoint": railjoint})
    assert (tmp_path / "results" / "studies" / "pad-stiffness" / "summary.md").is_file()


@pytest.mark.parametrize("call, fragment", [
    (lambda: railjoint.load_scenario(123), "a scenario is a TOML file path, a dict of sections or None, got int"),
    (lambda: railjoint.load_scenario(b"default.toml"), "got bytes"),
    (lambda: railjoint.load_scenario(None, track={"bays": 10**400}),
     "track.bays must lie in [4, 2000], got an integer of 401 digits"),
    (lambda: railjoint.run_study("formulas", out_dir=5), "out_dir must be a folder path, got int 5"),
    (lambda: railjoint.run_study("formulas", overrides="vehicle.speed=20"),
     'overrides are a list of "section.key=value" strings'),
])
def test_the_api_refuses_wrong_types_naming_what_it_takes(call, fragment):
    with pytest.raises(railjoint.ScenarioError) as error:
        call()
    assert fragment in str(error.value)


def test_numpy_numbers_are_numbers():
    import numpy as np
    s = railjoint.load_scenario(None, track={"bays": np.int64(90)}, joint={"depth": np.float64(0.001)})
    assert (s["track"]["bays"], s["joint"]["depth"]) == (90, 0.001)
    assert type(s["track"]["bays"]) is int and type(s["joint"]["depth"]) is float
