"""One source for every parameter (railjoint.scenario.parameters): the physics dataclasses, the scenario,
the FMUs' variables, units and DefaultExperiment, and the user guide's key table (docs/guide.md) agree with it."""
import dataclasses
import importlib
import importlib.util
import math
import re
from pathlib import Path

import pytest

from railjoint import scenario
from railjoint.scenario import parameters
from railjoint_track.parameters import TrackParameters
from railjoint_vehicle.vehicle import VehicleParameters

ROOT = Path(__file__).resolve().parents[1]
ALL = [(section, key, p) for section, keys in parameters.PARAMETERS.items() for key, p in keys.items()]


def test_every_physics_field_is_a_scenario_key_with_its_metadata():
    from railjoint_contact.parameters import ContactParameters, JointParameters
    for cls, section in ((ContactParameters, "contact"), (JointParameters, "joint"),
                         (VehicleParameters, "vehicle"), (TrackParameters, "track")):
        for f in dataclasses.fields(cls):
            if f.name in ("beam", "layers", *parameters.TRACK_JOINT_FIELDS, "sleepers"):
                continue  # the model choice; the structural joint's [joint] keys, track.sleeper
            p = parameters.PARAMETERS[section][f.name]
            assert (p.default, p.unit, p.minimum, p.maximum, p.description) == (
                f.default, f.metadata["unit"], f.metadata["minimum"], f.metadata["maximum"],
                f.metadata["description"]), (section, f.name)


def test_every_physics_field_is_a_scenario_key_with_the_dataclass_default():
    track = {f.name: f.default for f in dataclasses.fields(TrackParameters)}
    joint = {name: track.pop(name) for name in parameters.TRACK_JOINT_FIELDS}
    assert track.pop("sleepers") == () and parameters.DEFAULTS["track"]["sleeper"] == []
    assert set(track) - {"beam", "layers"} <= set(parameters.PARAMETERS["track"])
    for name, default in track.items():
        if name not in ("beam", "layers"):
            assert parameters.DEFAULTS["track"][name] == default, name
    # the structural joint's fields are the [joint] keys position, rotational_stiffness, ...
    for name, default in joint.items():
        assert parameters.DEFAULTS["joint"][name.removeprefix("joint_")] == default, name
    vehicle = {f.name: f.default for f in dataclasses.fields(VehicleParameters)}
    assert parameters.PARAMETERS["vehicle"].keys() == vehicle.keys()
    assert parameters.DEFAULTS["vehicle"] == vehicle
    assert scenario.DEFAULTS is parameters.DEFAULTS


@pytest.mark.parametrize("section,key,p", ALL, ids=[f"{s}.{k}" for s, k, _ in ALL])
def test_every_default_lies_within_its_bounds(section, key, p):
    assert p.problem(p.default) is None, (section, key, p.range_text())


@pytest.mark.parametrize("section,key,p", [a for a in ALL if not a[2].choices and
                                           not isinstance(a[2].default, str)],
                         ids=[f"{s}.{k}" for s, k, p in ALL if not p.choices and not isinstance(p.default, str)])
def test_out_of_bounds_and_non_finite_values_are_refused_naming_the_key(section, key, p):
    """Each bound, and nan and inf, gives a ScenarioError naming the key and the range."""
    bad = [math.nan, math.inf, -math.inf]
    if math.isfinite(p.maximum):
        bad.append(p.maximum * 10 if p.maximum > 0 else p.maximum + 1)
    if math.isfinite(p.minimum):
        bad.append(p.minimum - (abs(p.minimum) or 1.0))
    for value in bad:
        if math.isinf(value) and p.infinite:
            continue
        with pytest.raises(scenario.ScenarioError, match=re.escape(f"{section}.{key} ")):
            scenario.from_dict({section: {key: value}})


def test_the_bounds_admit_what_the_studies_and_verification_need():
    """16 elements per bay (verification meshes), the paper's 6 mm / 1.5 m joint, the studies'
    pad and support stiffnesses 1e7-1e9 N/m and wheelset masses 200-1200 kg."""
    scenario.from_dict({"track": {"elements_per_bay": 16}})
    scenario.from_dict({"joint": {"depth": 0.006, "length": 1.5}})
    for k in (1e7, 1e9):
        scenario.from_dict({"track": {"pad_stiffness": k, "support_stiffness": k}})
    for mass in (200.0, 1200.0):
        scenario.from_dict({"vehicle": {"wheelset_mass": mass}})


def test_a_parameter_marked_infinite_takes_inf():
    """For the rigid joint elements of the real-joints issue: ``infinite = True`` admits inf."""
    rigid = parameters.Parameter(1e9, "N/m", 0.0, math.inf, "a joint stiffness", infinite=True)
    assert rigid.problem(math.inf) is None and rigid.problem(math.nan) is not None
    assert rigid.problem(-1.0) is not None


def test_readme_key_table_is_current():
    """The user guide's table (docs/guide.md) between the markers is
    ``parameters.markdown_table()``; regenerate with
    ``python -c "from railjoint.scenario import parameters; print(parameters.markdown_table())"``."""
    text = (ROOT / "docs" / "guide.md").read_text()
    start, end = "<!-- parameters: begin -->\n", "<!-- parameters: end -->"
    assert start in text and end in text
    table = text.split(start, 1)[1].split(end, 1)[0]
    assert table == parameters.markdown_table()


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def slaves():
    pytest.importorskip("pythonfmu")
    return {
        "vehicle": _module(ROOT / "fmus/vehicle/railjoint_vehicle/railjoint_vehicle_fmu.py", "_v_fmu"),
        "contact": _module(ROOT / "fmus/contact/railjoint_contact/railjoint_contact_fmu.py", "_c_fmu"),
        "track": importlib.import_module("railjoint_track.adapter"),
    }


def test_the_fmus_units_and_contact_defaults_are_the_parameter_table(slaves):
    """The FMU adapters build their parameter tables from the same dataclass fields as the
    scenario (they cannot import the master): every FMU parameter is a scenario key with its
    unit and default."""
    units = parameters.UNITS
    for key, (unit, _) in slaves["vehicle"].PARAMETERS.items():
        assert units.get(f"vehicle.{key}", "") == unit, key
    track = slaves["track"]
    for table in (track.COMMON_PARAMETERS, track.TWO_LAYER_PARAMETERS, track.THREE_LAYER_PARAMETERS,
                  track.TIMOSHENKO_PARAMETERS):
        for key, (unit, _) in table.items():
            assert units.get(f"track.{key}", "") == unit, key
    for name, (default, unit, _) in slaves["contact"].PARAMETERS.items():
        key = name if "." in name else f"contact.{name}"
        section, field = key.split(".")
        assert parameters.DEFAULTS[section][field] == default, key
        assert units[key] == unit, key


def test_the_fmus_default_experiment_is_the_default_scenarios(slaves):
    start, stop, step = parameters.DEFAULT_EXPERIMENT
    for module, cls in ((slaves["vehicle"], "RailjointVehicle"), (slaves["contact"], "RailjointContact")):
        experiment = getattr(module, cls).default_experiment
        assert (experiment.start_time, experiment.stop_time, experiment.step_size) == (start, stop, step)
    experiment = slaves["track"].TrackSlave.default_experiment
    assert (experiment.start_time, experiment.stop_time, experiment.step_size) == (start, stop, step)


def test_the_fmus_declare_the_contracts_units(slaves):
    """check-fmu's units (railjoint.solvers.cosim.contract.UNITS) are the built-in FMUs' own."""
    from railjoint.solvers.cosim import contract
    for kind in ("vehicle", "contact"):
        declared = slaves[kind].UNITS
        for name in (n for names in contract.REQUIRED[kind].values() for n in names):
            if name in contract.UNITS:
                assert declared[name] == contract.UNITS[name], (kind, name)
    declared = slaves["track"].units({**slaves["track"].COMMON_PARAMETERS})
    for name in (n for names in contract.REQUIRED["track"].values() for n in names):
        assert declared[name] == contract.UNITS[name], ("track", name)
