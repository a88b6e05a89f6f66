"""``railjoint study NAME``: the paper's parametric studies as parallel, resumable sweeps.

Each study builds its cases (scenarios over the base scenario of the ``--set`` overrides), runs
them with :func:`railjoint.batch.sweep.run_sweep` and writes, into its folder (default
``results/studies/NAME``):

- ``NAME.csv`` (``-`` as ``_``): the tidy rows, one per run: the varied parameters, P1/P2 per wheel
  [N], max and min force [N], coupling iterations, wall time [s], status;
- PNG figures laid out like the paper's;
- ``summary.md``: the trends found, with numbers computed from the rows, set against the paper's
  findings where it states any.

The runs are kept in ``cases/`` (one JSON row per case, and an ``.npz`` time series for the
studies that plot time series), so a rerun skips the cases already done.  The CSV, figures and
summary are written into a temporary folder first and then moved into place.

Study options are ``--set study.KEY=VALUE`` items (TOML values), or the ``grid`` argument of
:func:`run_study` (a dict of the same keys, applied last): ``speeds`` [km/h], ``values`` (the
varied parameter, SI units), ``shapes`` ([[D, L], ...] in m), ``variants``
([[model, layers], ...]), ``vehicles`` (scenario files) and ``measured`` (a CSV); each study
takes the keys of its defaults (:data:`STUDIES`).  docs/studies.md describes every study.
"""
import math
import os
import time
from pathlib import Path

from ... import scenario
from ...atomic import staged_folder
from ...scenario.parameters import PARAMETERS
from .. import STUDY_NAMES, sweep
from . import elements, formulas, joint, parametric, series, track_faults
from ... import outputs
from .common import NO_DATA, Study, StudyRun, check_scenario, header, ok_rows, read_csv

#: The studies by name, in the paper's order.
STUDIES: dict[str, Study] = {s.name: s for s in sorted(
    (s for m in (series, elements, parametric, joint, formulas, track_faults)
     for s in m.STUDIES),
    key=lambda s: STUDY_NAMES.index(s.name))}
#: Default parent of a study's folder.
RESULTS = Path("results") / "studies"


def run_study(name: str, overrides=(), out_dir=None, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True, grid: dict | None = None,
              fmus: dict | None = None) -> Path:
    """Run study ``name`` and write its CSV, figures and ``summary.md``; returns the folder.

    ``overrides``: ``"section.key=value"`` items for the base scenario and ``"study.key=value"``
    study options; ``out_dir``: the study folder (default ``results/studies/<name>``);
    ``workers``, ``scheduler``, ``progress``, ``fmus``: as :func:`railjoint.batch.sweep.run_sweep`;
    ``grid``: study options overriding ``study.*`` (e.g. a small grid for tests).

    Raises :class:`railjoint.scenario.ScenarioError` (before running anything) for an unknown study
    (the message lists the names), an unknown or malformed option or override, a scenario key
    the study varies itself, bad ``workers``/``scheduler``, or an ``out_dir`` that is a file.
    Failed cases do not raise: they are rows with ``status = "failed"``, listed in summary.md.
    """
    study = get_study(name)
    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise scenario.ScenarioError(f'overrides are a list of "section.key=value" strings, got '
                                     f"{overrides!r:.80}")
    if not (out_dir is None or isinstance(out_dir, (str, os.PathLike))):
        raise scenario.ScenarioError(f"out_dir must be a folder path, got {type(out_dir).__name__} "
                                     f"{out_dir!r:.60}")
    settings = [o for o in overrides if not _is_option(o)]
    given = frozenset(_given(settings))
    options = parse_options(study, [o for o in overrides if _is_option(o)], grid)
    run = StudyRun(study, scenario.load(None, settings), options,
                   Path(out_dir) if out_dir is not None else RESULTS / name,
                   tuple(overrides), given)
    _check_given(study, given)
    try:
        sweep.check_options(workers, scheduler)
    except ValueError as error:
        raise scenario.ScenarioError(str(error)) from None
    check_scenario(not run.out_dir.exists() or run.out_dir.is_dir(),
                   f"--out {run.out_dir} exists and is not a folder")
    outputs.check_folder(run.out_dir)
    cases = study.build(run)
    sweep.check_scheduler(scheduler)  # before any folder is made
    started = time.perf_counter()
    with outputs.locked(run.out_dir):
        if cases:
            run.rows = sweep.run_sweep(cases, run.out_dir, workers, scheduler, progress, fmus,
                                       series=study.series)
        run.wall_time = time.perf_counter() - started
        return write_products(run)


def failed_cases(folder) -> int:
    """How many rows of the study CSVs in ``folder`` have ``status = "failed"``."""
    return sum(row.get("status") == "failed" for path in Path(folder).glob("*.csv")
               for row in read_csv(path))


def get_study(name: str) -> Study:
    """The study called ``name``; :class:`ScenarioError` naming the studies otherwise."""
    if name not in STUDIES:
        raise scenario.ScenarioError(f"unknown study {name!r}; studies: {', '.join(STUDIES)}")
    return STUDIES[name]


def write_products(run: StudyRun) -> Path:
    """The study's report files, written into a temporary folder and moved into ``run.out_dir``."""
    with staged_folder(run.out_dir, inside=True) as staging:
        run.study.report(run, staging)
        if run.rows and not ok_rows(run.rows):  # never a finding from no data
            (staging / "summary.md").write_text(header(run, _grid_text(run)) + "\n" + NO_DATA)
    return run.out_dir


def _grid_text(run: StudyRun) -> str:
    """The study's options as text for the header of a summary without results."""
    return "; ".join(f"{key} = {value!r}" for key, value in run.options.items())


# --- options ---------------------------------------------------------------------------------------

def _is_option(item: str) -> bool:
    return item.strip().startswith("study.")


def _given(settings) -> list[str]:
    """``section.key`` of every override (parsed as :func:`railjoint.scenario.load` does); an
    ``"auto"`` timing key is left to the study's own passage timing (the same rule, per case)."""
    out = []
    for item in settings:
        for section, values in scenario.parse_override(item).items():
            out += [f"{section}.{key}" for key, value in values.items() if value != "auto"]
    return out


def _check_given(study: Study, given) -> None:
    for key in given:
        option = "study.speeds" if key == "vehicle.speed" else "the study.* options"
        check_scenario(key not in study.varied,
                       f"study {study.name} sets {key} itself; give its values with {option} "
                       f"(study options: {', '.join(study.options) or 'none'})")


def parse_options(study: Study, items, grid: dict | None = None) -> dict:
    """The study's options: its defaults, updated from ``"study.key=value"`` items and then
    from ``grid``; each value checked against its default's kind."""
    options = dict(study.options)
    given = {}
    for item in items:
        given.update(scenario.parse_override(item)["study"])
    given.update(grid or {})
    for key, value in given.items():
        check_scenario(key in options, f"study {study.name}: unknown option study.{key}; options: "
                                       f"{', '.join(options) or 'none'}")
        options[key] = _checked_option(study, key, value)
    return options


def _checked_option(study: Study, key: str, value):
    """The option's value, checked like a scenario key: its kind, and each number finite and
    within the bounds of the scenario key it sets (:mod:`railjoint.scenario.parameters`)."""
    default = study.options[key]
    label = f"study {study.name}: study.{key}"
    if hasattr(value, "tolist"):  # a numpy array
        value = value.tolist()
    if key == "measured":
        check_scenario(isinstance(value, (str, os.PathLike)), f"{label} must be a file name")
        return str(value)
    check_scenario(isinstance(value, (list, tuple)) and len(value) > 0,
                   f"{label} must be a non-empty list, got {value!r}")
    checks = {"speeds": _positive_number, "values": _positive_number, "shapes": _shape,
              "variants": _variant, "vehicles": _path, "gaps": _non_negative_number,
              "sleepers": _sleeper_set}
    if key == "values" and all(isinstance(v, int) for v in default):
        checks["values"] = _positive_integer
    if key == "values" and _varies_an_infinite_key(study):
        checks["values"] = _positive_number_or_inf
    for item in value:
        problem = checks[key](item) or _out_of_bounds(study, key, item)
        check_scenario(problem is None, f"{label}: {problem}, got {item!r}")
    return tuple(tuple(v) if isinstance(v, list) else v for v in value)


def _varies_an_infinite_key(study: Study) -> bool:
    """Whether the study's ``values`` set a key that takes ``inf`` (a joint stiffness)."""
    varied = [v for v in study.varied if v != "vehicle.speed"]
    if not varied:
        return False
    section, name = varied[0].split(".")
    return PARAMETERS[section][name].infinite


def _positive_number_or_inf(v):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and not math.isnan(v)
    return None if ok else "each value must be a number > 0 (inf: rigid)"


def _out_of_bounds(study: Study, key: str, item) -> str | None:
    """Why a (well-formed) option value lies outside the bounds of the scenario key it sets."""
    if key == "speeds":
        speed = PARAMETERS["vehicle"]["speed"]
        return None if speed.problem(item / 3.6) is None else \
            f"each speed must lie in (0, {speed.maximum * 3.6:g}] km/h"
    if key == "shapes":
        for name, number in zip(("depth", "length"), item):
            problem = PARAMETERS["joint"][name].problem(number)
            if problem:
                return f"each shape's joint.{name} {problem}"
        return None
    if key == "values":
        varied = [v for v in study.varied if v != "vehicle.speed"]
        if varied:
            section, name = varied[0].split(".")
            problem = PARAMETERS[section][name].problem(item)
            return f"each value ({varied[0]}) {problem}" if problem else None
    return None


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _positive_number(v):
    return None if _number(v) and v > 0 else "each value must be a finite number > 0"


def _non_negative_number(v):
    return None if _number(v) and 0 <= v < math.inf else "each value must be a number >= 0"


def _sleeper_set(v):
    ok = (isinstance(v, (list, tuple)) and len(v) > 0
          and all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in v))
    return None if ok else "each sleeper set must be a non-empty list of sleeper indices"


def _positive_integer(v):
    return None if isinstance(v, int) and not isinstance(v, bool) and v >= 1 else \
        "each value must be an integer >= 1"


def _shape(v):
    ok = isinstance(v, (list, tuple)) and len(v) == 2 and all(_number(x) for x in v)
    return None if ok and v[0] >= 0 and v[1] > 0 else "each shape must be [depth >= 0, length > 0] in m"


def _variant(v):
    ok = (isinstance(v, (list, tuple)) and len(v) == 2
          and v[0] in scenario.CHOICES[("track", "model")]
          and v[1] in scenario.CHOICES[("track", "layers")])
    return None if ok else ('each variant must be [model, layers] with model "euler-bernoulli" or '
                            '"timoshenko" and layers 2 or 3')


def _path(v):
    return None if isinstance(v, str) and v else "each vehicle must be a scenario file name"


__all__ = ["STUDIES", "RESULTS", "run_study", "get_study", "parse_options",
           "write_products"]
