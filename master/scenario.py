"""Scenario: the TOML input of a run, its defaults, overrides and validation.

A scenario is a dict of sections (``track``, ``vehicle``, ``contact``, ``joint``,
``irregularity``, ``simulation``) of keys in SI units, and a ``name``: a label, reduced to a safe file-name
component (it names ``results/<name>`` but can never choose where files go).  Every key's
default, unit and bounds come from :mod:`railjoint.parameters`.  Every problem raises
:class:`ScenarioError` with a message that names the key and the allowed range; the CLI turns
it into exit code 2.
"""
import copy
import math
import re
import tomllib
from pathlib import Path

from railjoint_contact.geometry import GRID_SPACING, ProfileError, read_profile
from railjoint_contact.irregularity import harmonics
from railjoint_track.parameters import TrackParameters, check_track_parameters, sleeper_overrides

from . import schedule, steplimits
from .errors import ScenarioError
from .parameters import APPROACH, PARAMETERS
from .parameters import DEFAULTS as PARAMETERS_DEFAULTS

#: [track] keys that choose the track FMU rather than parametrize it
TRACK_CHOICE = {"model": "euler-bernoulli", "layers": 2, "fmu": ""}
#: [track] keys of each built-in track model beside the common ones
TRACK_MODEL_KEYS = {
    "layers=2": ("support_stiffness", "support_damping"),
    "layers=3": ("ballast_mass", "ballast_stiffness", "ballast_damping", "subgrade_stiffness",
                 "subgrade_damping", "ballast_shear_stiffness", "ballast_shear_damping"),
    "model=timoshenko": ("rail_shear_modulus", "rail_shear_coefficient", "rail_area"),
}

#: The scenario's name and sections of ``{key: default}`` (from :mod:`railjoint.parameters`).
DEFAULTS = PARAMETERS_DEFAULTS
#: The keys that pick among names or numbers: ``(section, key) -> allowed values``.
CHOICES = {(section, key): p.choices for section, keys in PARAMETERS.items()
           for key, p in keys.items() if p.choices}
#: ``simulation.duration = "auto"`` ends the run this long after the last P2 window [s].
AUTO_TAIL = 0.01
#: Most steps a run may take (13 columns of 8 bytes a step: 0.52 GB of time series; the
#: longest run the bounds admit at the default step, 100 s, takes 5e6).
MAX_STEPS = 5_000_000
#: Longest scenario name kept (a label, one file-name component of ``results/<name>``).
NAME_LENGTH = 100
#: Physics field names of the [joint] keys the track takes (messages of check_track_parameters).
_TRACK_JOINT_FIELDS = {"joint_rotational_stiffness": "joint.rotational_stiffness",
                       "joint_shear_stiffness": "joint.shear_stiffness",
                       "joint_position": "joint.position"}


def load(path=None, overrides=()) -> dict:
    """The default scenario, updated from the TOML file at ``path`` and ``section.key=value``."""
    scenario = copy.deepcopy(DEFAULTS)
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except UnicodeDecodeError:
            raise ScenarioError(f"cannot read scenario {path}: not a UTF-8 text (TOML) file") from None
        except (OSError, tomllib.TOMLDecodeError) as error:
            raise ScenarioError(f"cannot read scenario {path}: {error}") from None
        scenario["name"] = label(Path(path).stem)
        _merge(scenario, data, source=str(path))
        fmu = scenario["track"]["fmu"]
        if fmu and not Path(fmu).is_absolute():  # relative to the scenario file
            scenario["track"]["fmu"] = str(Path(path).parent / fmu)
        profile = scenario["joint"]["profile"]
        if profile and not Path(profile).is_absolute():
            scenario["joint"]["profile"] = str(Path(path).parent / profile)
    for item in overrides:
        _merge(scenario, parse_override(item), source="--set")
    validate(scenario)
    return scenario


def from_dict(data: dict, source: str = "scenario") -> dict:
    """The default scenario updated with the nested dict ``data`` (sections of keys), validated."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a dict of sections, got {data!r}")
    scenario = copy.deepcopy(DEFAULTS)
    _merge(scenario, data, source=source)
    validate(scenario)
    return scenario


def load_any(source=None, sections: dict | None = None) -> dict:
    """:func:`load` (``source`` a path or None) or :func:`from_dict` (``source`` a dict), then
    updated with ``sections`` (``{section: {key: value}}``, applied last), validated."""
    if isinstance(source, dict):
        data = copy.deepcopy(source)
    else:
        data = to_dict(load(source)) if source is not None else {}
    for section, values in (sections or {}).items():
        if section == "name" or not isinstance(values, dict) or not isinstance(data.get(section, {}), dict):
            data[section] = values
        else:
            data[section] = {**data.get(section, {}), **values}
    return from_dict(data, source=str(source) if source is not None and not isinstance(source, dict)
                     else "scenario")


def to_dict(s: dict) -> dict:
    """A deep copy of the scenario ``s`` (plain dicts), e.g. to edit and pass to :func:`from_dict`."""
    return copy.deepcopy(s)


def label(name) -> str:
    """``name`` reduced to a safe file-name component: letters, digits, ``.``, ``-``, ``_``;
    other characters become ``_``; no leading or trailing ``.``/``_``/``-``; ``"unnamed"`` if
    nothing is left.  So ``"../../x"`` is ``"x"`` and ``"/abs/dir"`` is ``"abs_dir"``."""
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._-")[:NAME_LENGTH].strip("._-")
    return text or "unnamed"


def parse_override(item: str) -> dict:
    """``"section.key=value"`` as a nested dict; the value is read as TOML, else as a string."""
    target, sep, text = item.partition("=")
    section, dot, key = target.partition(".")
    section, key = section.strip(), key.strip()
    if not sep or not dot or not key or not section:
        raise ScenarioError(f"--set expects section.key=value, got {item!r}")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    return {section: {key: value}}


def _merge(scenario: dict, data: dict, source: str) -> None:
    for section, values in data.items():
        if section == "name":
            if not isinstance(values, str):
                raise ScenarioError(f"{source}: name must be a string (a label), got {values!r}")
            scenario["name"] = label(values)
            continue
        if section not in DEFAULTS:
            valid = ", ".join(s for s in DEFAULTS if s != "name")
            raise ScenarioError(f"{source}: unknown section [{section}]; valid sections: {valid}")
        if not isinstance(values, dict):
            raise ScenarioError(f"{source}: [{section}] must be a table (section) of keys, "
                                f"got {section} = {values!r}")
        for key, value in values.items():
            if key not in DEFAULTS[section]:
                valid = ", ".join(DEFAULTS[section])
                raise ScenarioError(f"{source}: unknown key {section}.{key}; valid keys: {valid}")
            scenario[section][key] = _coerce(section, key, value)


def _coerce(section: str, key: str, value):
    parameter = PARAMETERS[section][key]
    default = parameter.default
    name = f"{section}.{key}"
    if (section, key) == ("track", "sleeper"):
        return _sleeper_tables(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ScenarioError(f"{name} must be a string, got {value!r}")
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ScenarioError(f"{name} must be true or false, got {value!r}")
        return value
    if parameter.auto and value == "auto":
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        alternative = ' or "auto"' if parameter.auto else ""
        raise ScenarioError(f"{name} must be a number{alternative}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value) and not (
            parameter.infinite and math.isinf(value)):
        raise ScenarioError(f"{name} must be finite, in {parameter.range_text()}, got {value!r}")
    if isinstance(default, int):
        if float(value) != int(value):
            raise ScenarioError(f"{name} must be an integer, got {value!r}")
        return int(value)
    return float(value)


def _sleeper_tables(value) -> list:
    """``[[track.sleeper]]`` tables (or an inline array of them) as a list of dicts, checked
    for their keys and kinds (ranges are checked with the track, :func:`validate`)."""
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list):
        raise ScenarioError(f"track.sleeper must be an array of tables, e.g. "
                            f"[{{index = 45, gap = 0.001}}], got {value!r}")
    try:
        items = sleeper_overrides(value)
    except ValueError as error:
        raise ScenarioError(f"track.sleeper: {error}") from None
    return [{k: v for k, v in vars(item).items() if v is not None and (k != "gap" or v != 0.0)}
            for item in items]


def validate(s: dict) -> None:
    """Resolve ``"auto"`` timing (:func:`resolve_auto`, in place), check ranges, geometry and
    (unless ``simulation.check_step = false``) the step limits of :mod:`railjoint.steplimits`;
    raise :class:`ScenarioError` on the first problem."""
    for section, key in (("vehicle", "start_position"), ("simulation", "duration")):
        problem = PARAMETERS[section][key].problem(s[section][key])  # a number, before its use
        if problem:
            raise ScenarioError(f"{section}.{key} {problem}, got {s[section][key]!r}")
    resolve_auto(s)
    for section, keys in PARAMETERS.items():
        for key, parameter in keys.items():
            problem = parameter.problem(s[section][key])
            if problem:
                raise ScenarioError(f"{section}.{key} {problem}, got {s[section][key]!r}")
    length = track_length(s)
    for section, key in (("track", "monitor_position"), ("joint", "position")):
        if not 0.0 <= s[section][key] <= length:
            raise ScenarioError(f"{section}.{key} must lie on the track [0, {length:g}] m, "
                                f"got {s[section][key]!r}")
    v, sim = s["vehicle"], s["simulation"]
    trailing = v["start_position"] - 2.0 * v["half_wheelbase"]
    if trailing < 0.0 or v["start_position"] > length:
        raise ScenarioError(f"vehicle.start_position must keep both wheels on the track: "
                            f"allowed [{2 * v['half_wheelbase']:g}, {length:g}] m, "
                            f"got {v['start_position']!r}")
    end = v["start_position"] + v["speed"] * sim["duration"]
    if end > length:
        raise ScenarioError(f"simulation.duration: the leading wheel would reach {end:.3f} m, past "
                            f"the track end at {length:g} m; allowed duration <= "
                            f"{(length - v['start_position']) / max(v['speed'], 1e-300):.4g} s")
    if sim["duration"] / sim["step"] > MAX_STEPS:
        raise ScenarioError(f"simulation.step: {sim['duration']!r} s in steps of {sim['step']!r} s "
                            f"is {sim['duration'] / sim['step']:.3g} steps, more than {MAX_STEPS:.0e} "
                            f"(about {MAX_STEPS * 104 / 1e9:.2g} GB of time series); allowed "
                            f"simulation.step >= {sim['duration'] / MAX_STEPS:.3g} s")
    if sim["step"] > sim["duration"]:
        raise ScenarioError(f"simulation.step must be <= simulation.duration ({sim['duration']!r}), "
                            f"got {sim['step']!r}")
    _validate_track_choice(s)
    _validate_geometry(s)
    schedule.check(s)
    if sim["check_step"]:
        found = steplimits.problems(s)
        if found:
            raise ScenarioError(f"{found[0][1]}; simulation.check_step = false runs it anyway, "
                                f"with warnings in summary.json")


def resolve_auto(s: dict) -> None:
    """Replace ``vehicle.start_position = "auto"`` and ``simulation.duration = "auto"`` in ``s``
    by the studies' passage timing: the leading wheel starts ``APPROACH`` (0.75 m) of level rail
    before the dip; the run ends when the trailing wheel's P2 window (and the P2 filter's
    half-width) has passed, plus 10 ms, rounded up to whole steps."""
    from .results.peaks import P2_WINDOW, kernel_half_width
    v, sim, joint = s["vehicle"], s["simulation"], s["joint"]
    if v["start_position"] == "auto":
        if joint["shape"] == "measured" and joint["profile"]:
            try:
                before = -float(read_profile(joint["profile"])[0][0])
            except ProfileError as error:
                raise ScenarioError(f"joint.profile: {error}") from None
        else:
            before = 0.5 * joint["length"]
        v["start_position"] = round(joint["position"] - max(before, 0.0) - APPROACH, 9)
    if sim["duration"] == "auto":
        if not v["speed"] > 0.0:
            raise ScenarioError('simulation.duration = "auto" needs vehicle.speed > 0 (the wheels '
                                f"must reach the joint), got vehicle.speed = {v['speed']!r}")
        travel = joint["position"] - v["start_position"] + 2.0 * v["half_wheelbase"]
        duration = max(travel, 0.0) / v["speed"] + P2_WINDOW[1] + kernel_half_width() + AUTO_TAIL
        sim["duration"] = round(math.ceil(duration / sim["step"] - 1e-9) * sim["step"], 12)


def _validate_geometry(s: dict) -> None:
    """Joint shape, step, measured profile and random irregularity are consistent."""
    joint, contact, irregularity = s["joint"], s["contact"], s["irregularity"]
    if joint["step_height"] != 0.0 and not contact["wheel_filter"]:
        raise ScenarioError(f"joint.step_height = {joint['step_height']!r} needs "
                            f"contact.wheel_filter = true (a point follower meets an infinite "
                            f"slope at a step)")
    if joint["shape"] == "measured":
        if not joint["profile"]:
            raise ScenarioError('joint.shape = "measured" needs joint.profile = "file.csv" '
                                '(position relative to joint.position [m], irregularity [m])')
        try:
            read_profile(joint["profile"])
        except ProfileError as error:
            raise ScenarioError(f"joint.profile: {error}") from None
    elif joint["profile"]:
        raise ScenarioError(f'joint.profile applies to joint.shape = "measured" only, got '
                            f'joint.shape = {joint["shape"]!r}')
    if irregularity["spectrum"] != "none":
        low, high = irregularity["min_wavelength"], irregularity["max_wavelength"]
        if low < 10.0 * GRID_SPACING:
            raise ScenarioError(f"irregularity.min_wavelength must be >= {10 * GRID_SPACING:g} m, "
                                f"got {low!r}")
        try:
            harmonics(low, high, track_length(s))
        except ValueError as error:
            raise ScenarioError(str(error)) from None


def _validate_track_choice(s: dict) -> None:
    """The track FMU choice is consistent, and no key is set that the chosen model ignores."""
    track = s["track"]
    if track["fmu"]:
        if s["simulation"]["solver"] == "monolithic":
            raise ScenarioError("track.fmu: a user track FMU runs in the co-simulation only; "
                                'set simulation.solver = "cosim"')
        for key in ("model", "layers"):
            if track[key] != TRACK_CHOICE[key]:
                raise ScenarioError(f"track.{key}: track.fmu = {track['fmu']!r} replaces the "
                                    f"built-in models; leave track.{key} unset")
        if not Path(track["fmu"]).is_file():
            raise ScenarioError(f"track.fmu: no such file {track['fmu']!r}")
        return
    try:  # the physics package's ranges for the keys of the variants (messages name the field)
        check_track_parameters(track_parameters(s))
    except ValueError as error:
        text = str(error)
        for field_name, key in _TRACK_JOINT_FIELDS.items():
            if text.startswith(field_name):
                raise ScenarioError(key + text[len(field_name):]) from None
        if text.startswith("sleeper"):
            raise ScenarioError(f"track.sleeper: {text}") from None
        raise ScenarioError(f"track.{error}") from None
    active = {f"layers={track['layers']}", f"model={track['model']}"}
    for choice, keys in TRACK_MODEL_KEYS.items():
        for key in keys:
            if choice not in active and track[key] != DEFAULTS["track"][key]:
                raise ScenarioError(f"track.{key} does not apply to the chosen track (track.model = "
                                    f"{track['model']!r}, track.layers = {track['layers']}); it "
                                    f"needs track.{choice.replace('=', ' = ')}")


def shipped(name: str) -> Path:
    """The path of the scenario file ``name`` (``"passenger"``, ``"locomotive"``, ``"default"``)
    shipped with the package (``railjoint/scenarios/<name>.toml``, package data)."""
    from importlib.resources import files
    path = Path(str(files("railjoint") / "scenarios" / f"{name}.toml"))
    if not path.is_file():
        names = ", ".join(sorted(p.stem for p in path.parent.glob("*.toml")))
        raise ScenarioError(f"no shipped scenario {name!r}; shipped: {names}")
    return path


#: The built-in track FMUs (``railjoint.tools.build.FMUS`` names) by ``(track.model, track.layers)``.
TRACK_MODELS = {"track": ("euler-bernoulli", 2), "track_timoshenko": ("timoshenko", 2),
                "track_ballast": ("euler-bernoulli", 3), "track_timoshenko_ballast": ("timoshenko", 3)}


def track_fmu(s: dict) -> str:
    """Name of the built-in track FMU the scenario chooses (:data:`TRACK_MODELS`)."""
    choice = (s["track"]["model"], s["track"]["layers"])
    return next(name for name, models in TRACK_MODELS.items() if models == choice)


def track_model_overrides(name: str) -> list[str]:
    """The ``--set`` overrides that choose the built-in track FMU ``name``."""
    model, layers = TRACK_MODELS[name]
    return [f'track.model="{model}"', f"track.layers={layers}"]


def track_parameters(s: dict) -> TrackParameters:
    """The physics parameters of the scenario's built-in track model."""
    values = {k: v for k, v in s["track"].items() if k not in TRACK_CHOICE and k != "sleeper"}
    joint = s["joint"]
    return TrackParameters(**values, beam=s["track"]["model"], layers=s["track"]["layers"],
                           joint_position=joint["position"],
                           joint_rotational_stiffness=joint["rotational_stiffness"],
                           joint_shear_stiffness=joint["shear_stiffness"],
                           sleepers=sleeper_overrides(s["track"]["sleeper"]))


def has_structural_joint(s: dict) -> bool:
    """True when a joint stiffness is finite (the rail is split at joint.position)."""
    return not (math.isinf(s["joint"]["rotational_stiffness"])
                and math.isinf(s["joint"]["shear_stiffness"]))


def json_safe(value):
    """``value`` (a scenario or part of one) with ``inf`` as None, for JSON (``null``: a rigid
    joint component)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return None
    return value


def track_length(s: dict) -> float:
    """``bays * sleeper_spacing`` [m]."""
    return s["track"]["bays"] * s["track"]["sleeper_spacing"]


def to_toml(s: dict) -> str:
    """The scenario as TOML text (the inverse of :func:`load`: strings escaped by ``tomli_w``)."""
    import tomli_w
    return tomli_w.dumps({"name": s["name"], **{k: s[k] for k in DEFAULTS if k != "name"}})
