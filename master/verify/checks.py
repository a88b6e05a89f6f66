"""The physics checks of ``railjoint verify``, as one table (:data:`CHECKS`) that the report
and the tests (``tests/verify/test_checks.py``, parametrized over it) both run, so each bound is
stated once.

Each check is a function ``(quick) -> rows``; a row is ``{"check", "measured", "reference",
"error", "tolerance", "ok"}`` with the first five as text.  The measurements come from
:mod:`.receptance` (track in the frequency domain), :mod:`.statics` (statics and energy) and
:mod:`.limits` (P1, P2 -> P0 as the depth or the speed -> 0).  SI units, displacements
positive downward.
"""
import dataclasses

import numpy as np

from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters

from .limits import LIMIT_DEPTHS, LIMIT_SPEEDS, QUICK_LIMIT_DEPTHS, QUICK_LIMIT_SPEEDS, dynamic_limits
from .receptance import (default_bands, default_positions, pinned_pinned_frequency, receptance,
                         receptance_peaks, timoshenko_pinned_pinned_frequency, two_mass_damping_ratios,
                         two_mass_frequencies, two_mass_peak_frequencies)
from .statics import (static_compression_error, three_layer_pair_error, undamped_energy_drift,
                      winkler_error)


#: The bound of every check, stated once: the report rows and the tests use these (the reasons
#: are at the tests, tests/verify/test_receptance.py, tests/verify/test_limits.py,
#: tests/physics/test_track_variants.py).
TOLERANCES = {
    "winkler": 0.03,                   # FE static deflection vs the Winkler beam (relative)
    "hertz_compression": 1e-9,         # static contact compression vs G P0^(2/3) (relative)
    "energy_drift": 1e-10,             # undamped track, of the largest strain energy
    "pinned_pinned": 0.02,             # FE pinned-pinned peak vs (pi/d)^2 sqrt(EI/m)/2pi
    "sleeper_dip": 0.10,               # the anti-resonance above a sleeper lies within f_pp (1 + this)
    "two_mass": 0.10,                  # full-track / rail-on-pad peaks vs the two-mass estimates
    "static_receptance": 1e-9,         # receptance at 0 Hz vs the static K solve (relative)
    "timoshenko_pinned_pinned": 0.02,  # Timoshenko FE peak vs the simply supported span
    "three_layer": 1e-12,              # three-layer statics vs the hand solution (relative)
    "flat_rail": 0.01,                 # (P - P0)/P0 at joint depth 0 (the sleeper-passing ripple)
    "linear_in_speed": 0.05,           # (P - P0)/V at the two lowest speeds agree within this
}


def relative_change(reference, value):
    """The relative change from ``reference`` to ``value``, ``value / reference - 1``; None if
    either is None."""
    return None if value is None or reference is None else value / reference - 1.0


def _pct_text(x):
    return f"{100 * x:g} %"


def _row(check, measured, reference, error, tolerance, ok):
    return {"check": check, "measured": measured, "reference": reference, "error": error,
            "tolerance": tolerance, "ok": bool(ok)}


def _percent(x):
    return "n/a" if x is None else f"{100.0 * x:+.3f} %"


def _hz(f):
    return "none" if f is None else f"{f:.1f} Hz"


def _variant_rows(quick: bool) -> list:
    """Report rows of the alternative track models: Timoshenko rail, three layers."""
    p = TrackParameters()
    timoshenko = dataclasses.replace(p, beam="timoshenko")
    exact = timoshenko_pinned_pinned_frequency(timoshenko)
    # one band over both theories: the default band is built around the Euler-Bernoulli formula
    fe = receptance_peaks(timoshenko, bands={"pp": (800.0, 1800.0)},
                          positions={"midspan": default_positions(p)["midspan"]})["pp"]["midspan"]["peak"]
    err = relative_change(exact, fe)
    rows = [_row("Timoshenko rail: pinned-pinned peak at mid-span (4 el./bay)", _hz(fe),
                 f"{exact:.1f} Hz (simply supported Timoshenko span)", _percent(err),
                 _pct_text(TOLERANCES["timoshenko_pinned_pinned"]),
                 err is not None and abs(err) < TOLERANCES["timoshenko_pinned_pinned"])]
    e = three_layer_pair_error(p)
    rows.append(_row("three layers: static deflections, two sleepers, shear-coupled ballast",
                     f"{e:.1e}", "hand solution", f"{e:.1e}", f"{TOLERANCES['three_layer']:g}",
                     e < TOLERANCES["three_layer"]))
    return rows


def _static_rows(quick: bool) -> list:
    """Winkler deflection, Hertz compression of the static state, undamped energy drift."""
    p = TrackParameters()
    rows = []
    for label, x in (("above a sleeper", 27.0), ("at mid-span", 27.3)):
        e = winkler_error(p, x)
        rows.append(_row(f"static deflection {label} vs Winkler beam", _percent(e), "P beta/(2k)",
                         _percent(e), _pct_text(TOLERANCES["winkler"]), abs(e) < TOLERANCES["winkler"]))
    e = static_compression_error()
    rows.append(_row("Hertz compression in the coupled static state", _percent(e), "G P0^(2/3)",
                     _percent(e), f"{TOLERANCES['hertz_compression']:g}",
                     abs(e) < TOLERANCES["hertz_compression"]))
    e = undamped_energy_drift(2_000 if quick else 10_000)
    rows.append(_row("energy drift, undamped track, constant load", f"{e:.1e}", "0 (exact)",
                     f"{e:.1e}", f"{TOLERANCES['energy_drift']:g} of max strain energy",
                     e < TOLERANCES["energy_drift"]))
    return rows


def _receptance_rows(quick: bool) -> list:
    """Pinned-pinned, full-track and rail-on-pad resonances; the receptance at 0 Hz."""
    p = TrackParameters()
    light = TrackParameters(pad_damping=p.pad_damping / 10, support_damping=p.support_damping / 10)
    default, lightly = receptance_peaks(p), receptance_peaks(light)
    rows = _pinned_pinned_rows(p, default)
    undamped, damped = two_mass_frequencies(light), two_mass_peak_frequencies(p)
    for band, label in (("full_track", "full-track"), ("rail_on_pad", "rail-on-pad")):
        for where in ("sleeper", "midspan"):
            fe = lightly[band][where]["peak"]
            e = relative_change(undamped[band], fe)
            rows.append(_row(f"{label} peak, {where}, damping / 10", _hz(fe),
                             f"{undamped[band]:.1f} Hz two-mass", _percent(e),
                             _pct_text(TOLERANCES["two_mass"]),
                             e is not None and abs(e) < TOLERANCES["two_mass"]))
    for where in ("sleeper", "midspan"):
        fe = default["full_track"][where]["peak"]
        e = relative_change(damped["full_track"], fe)
        rows.append(_row(f"full-track peak, {where}, default damping", _hz(fe),
                         f"{_hz(damped['full_track'])} damped two-mass", _percent(e),
                         _pct_text(TOLERANCES["two_mass"]),
                         e is not None and abs(e) < TOLERANCES["two_mass"]))
    zeta = two_mass_damping_ratios(p)["rail_on_pad"]
    fe_pad = [default["rail_on_pad"][w]["peak"] for w in ("sleeper", "midspan")]
    rows.append(_row("rail-on-pad peak, default damping", ", ".join(_hz(f) for f in fe_pad),
                     f"{_hz(damped['rail_on_pad'])} (two-mass zeta {zeta:.2f})", "n/a",
                     "both without a peak", damped["rail_on_pad"] is None
                     and all(f is None for f in fe_pad)))
    model, x = TrackModel(p), default_positions(p)["midspan"]
    model.set_static([x], [1.0])
    static = model.rail_displacement(x)
    alpha = receptance(p, x, [0.0])[0]
    e = abs(alpha - static) / abs(static)
    rows.append(_row("receptance at 0 Hz vs static K solve", f"{alpha.real:.6e} m/N",
                     f"{static:.6e} m/N", f"{e:.1e}", f"{TOLERANCES['static_receptance']:g}",
                     e < TOLERANCES["static_receptance"]))
    return rows


def _pinned_pinned_rows(p: TrackParameters, default: dict) -> list:
    """The pinned-pinned peak at mid-span against the formula and a finer mesh; the dip above a
    sleeper."""
    fpp = pinned_pinned_frequency(p)
    fe4 = default["pinned_pinned"]["midspan"]["peak"]
    err = relative_change(fpp, fe4)
    rows = [_row("pinned-pinned peak at mid-span (4 el./bay)", _hz(fe4),
                 f"{fpp:.1f} Hz (pi/d)^2 sqrt(EI/m)/2pi", _percent(err), _pct_text(TOLERANCES["pinned_pinned"]),
                 err is not None and abs(err) < TOLERANCES["pinned_pinned"])]
    fine = TrackParameters(elements_per_bay=8)
    fe8 = receptance_peaks(fine, bands={"pp": default_bands(fine)["pinned_pinned"]},
                           positions={"midspan": default_positions(fine)["midspan"]}
                           )["pp"]["midspan"]["peak"]
    shift = relative_change(fe4, fe8)
    rows.append(_row("pinned-pinned peak, 8 vs 4 el./bay", _hz(fe8), _hz(fe4), _percent(shift),
                     "< 4-element error to formula",
                     shift is not None and err is not None and abs(fe8 - fe4) < abs(fe4 - fpp)))
    dip = default["pinned_pinned"]["sleeper"]["dip"]
    rows.append(_row("pinned-pinned dip above a sleeper (no peak)", _hz(dip), f"{fpp:.1f} Hz",
                     _percent(relative_change(fpp, dip)), f"0 to +{_pct_text(TOLERANCES['sleeper_dip'])}",
                     default["pinned_pinned"]["sleeper"]["peak"] is None and dip is not None
                     and fpp < dip < (1.0 + TOLERANCES["sleeper_dip"]) * fpp))
    return rows


def _depth_limit_row(name: str, depths, excess) -> dict:
    """P - P0 over the depths (the last one 0): monotone while there is a dip; on level rail no
    P1 (no impact peak stands out), and P2 absent or within the sleeper-passing ripple."""
    d, level = np.array(excess[:-1], dtype=float), excess[-1]
    flat = TOLERANCES["flat_rail"]
    ok = (np.all(np.diff(d) < 0.0) and (level is None if name == "P1" else
                                          level is None or abs(level) < flat))
    shown = ", ".join("none" if v is None else f"{100 * v:.2f}" for v in excess)
    return _row(f"{name} - P0 vs joint depth {', '.join(f'{x * 1e3:g}' for x in depths)} mm",
                shown + " % of P0", "monotone; at depth 0 " + ("no impact peak" if name == "P1"
                                                              else f"none or < {_pct_text(flat)} (ripple)"),
                "none" if level is None else _percent(level),
                f"P1: none at depth 0; P2: none or < {_pct_text(flat)}", ok)


def _limit_rows(quick: bool) -> list:
    """P1 - P0 and P2 - P0 as the joint depth or the speed go to 0, and against Jenkins."""
    depths = QUICK_LIMIT_DEPTHS if quick else LIMIT_DEPTHS
    speeds = QUICK_LIMIT_SPEEDS if quick else LIMIT_SPEEDS
    by_depth, by_speed = dynamic_limits(depths=depths), dynamic_limits(speeds=speeds)
    rows = []
    for key in ("dP1", "dP2"):
        name = key[1:]
        rows.append(_depth_limit_row(name, depths, [r[key] for r in by_depth]))
        v = np.array([r[key] for r in by_speed])
        per_speed = v[-2:] / np.array(speeds[-2:])
        linear = per_speed[1] / per_speed[0] - 1.0
        rows.append(_row(f"{name} - P0 vs speed {', '.join(f'{x:g}' for x in speeds)} m/s",
                         ", ".join(f"{100 * x:.2f}" for x in v) + " % of P0",
                         f"monotone, linear in V ({speeds[-2]:g} vs {speeds[-1]:g} m/s)",
                         _percent(linear), _pct_text(TOLERANCES["linear_in_speed"]),
                         np.all(np.diff(v) < 0.0) and abs(linear) < TOLERANCES["linear_in_speed"]))
        slow = by_speed[-1]
        jenkins = (slow[f"jenkins_{name}"] - slow["P0"]) / slow["P0"]
        rows.append(_row(f"{name} - P0 at {slow['speed']:g} m/s vs Jenkins (linear in 2aV)",
                         f"{100 * slow[key]:.2f} % of P0", f"{100 * jenkins:.2f} % of P0",
                         _percent(slow[key] / jenkins - 1.0), "0.5 to 1 x Jenkins",
                         0.5 * jenkins < slow[key] < jenkins))
    return rows


#: The checks by name, in the report's order: each ``(quick) -> rows``.
CHECKS = {
    "statics and energy": _static_rows,
    "track receptance": _receptance_rows,
    "track variants": _variant_rows,
    "limits of depth and speed": _limit_rows,
}


def report_checks(quick: bool = False) -> list:
    """The rows of every check of :data:`CHECKS` (``quick``: a shorter energy run and a subset
    of the limit cases, :data:`~railjoint.verify.limits.QUICK_LIMIT_DEPTHS`)."""
    return [row for check in CHECKS.values() for row in check(quick)]
