"""Numbers of the rail's local-deflection correction and of the pad width (issue 10, items 3-4).

Prints, with the monolithic solver and the track physics directly:

- the default scenario's leading-wheel P1/P2 on the Euler-Bernoulli and the Timoshenko rail;
- the Timoshenko rail's static point stiffness ``P / zr`` at 0, s/16, s/8, s/4, s/2 of a bay
  from the central sleeper, at 4 and 16 elements per bay (and with a 0.15 m pad);
- on level rail (joint depth 0) at 100 km/h, 4 elements per bay: the amplitude of the leading
  wheel's raw contact force at the element-passing frequency V/l_e (Hann window over the last
  0.25 s of the default 0.7 s run) and the peak-to-peak of that force low-passed as for P2
  (railjoint.results.peaks.low_pass), over the same window, both in % of P0; point supports and 0.15 m pads.

Run from the repository root: ``.venv/bin/python bench/local_deflection.py [--pad-width W]``.
Works with the code before the correction too (no pad width there: those rows are skipped).
"""
import argparse
from dataclasses import fields

import numpy as np

from railjoint import scenario
from railjoint.solvers import monolithic
from railjoint.results.peaks import low_pass, wheel_peaks
from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters

HAS_PAD_WIDTH = "pad_width" in {f.name for f in fields(TrackParameters)}
WINDOW = 0.25  # [s] of level rail, the end of the run


def rail_under_load(model: TrackModel, x: float, force: float) -> float:
    """Rail displacement under a static point force at x (with the local term when there is one)."""
    model.set_static([x], [force])
    try:
        return model.rail_response(x, force)[0]
    except TypeError:  # the code before the correction: no local term
        return model.rail_response(x)[0]


def point_stiffness(params: TrackParameters, fraction: float, force: float = 1.0e5) -> float:
    """Static point stiffness [N/m] at ``fraction`` of a bay right of the central sleeper."""
    model = TrackModel(params)
    x = params.bays // 2 * params.sleeper_spacing + fraction * params.sleeper_spacing
    return force / rail_under_load(model, x, force)


def peaks_table(pad_width: float) -> None:
    for model in ("euler-bernoulli", "timoshenko"):
        sets = [f'track.model="{model}"'] + ([f"track.pad_width={pad_width}"] if pad_width else [])
        s = scenario.load(None, sets)
        r = monolithic.run(s)
        c = r.columns
        for j in (1, 2):
            p = wheel_peaks(c["time"], c[f"F{j}"], c[f"x{j}"], s["joint"]["position"])
            print(f"  {model:16s} wheel {j}: P1 = {p['P1'] / 1e3:.2f} kN (t {p['t_P1'] * 1e3:.3f} ms), "
                  f"P2 = {p['P2'] / 1e3:.2f} kN (t {p['t_P2'] * 1e3:.2f} ms)")


def stiffness_table(pad_width: float) -> None:
    fractions = (0.0, 1 / 16, 1 / 8, 1 / 4, 1 / 2)
    print("  fraction of a bay: " + "  ".join(f"{f:8.4f}" for f in fractions))
    values = {}
    for epb in (4, 16):
        extra = {"pad_width": pad_width} if pad_width else {}
        p = TrackParameters(beam="timoshenko", elements_per_bay=epb, **extra)
        values[epb] = [point_stiffness(p, f) for f in fractions]
        print(f"  {epb:2d} el/bay [MN/m]:  " + "  ".join(f"{k / 1e6:8.3f}" for k in values[epb]))
    print("  4 vs 16 [%]:       " + "  ".join(f"{(a / b - 1) * 100:+8.3f}"
                                             for a, b in zip(values[4], values[16])))


def ripple(model: str, pad_width: float) -> tuple[float, float]:
    """(amplitude at V/l_e, low-passed peak-to-peak) of F1 on level rail, % of P0."""
    sets = [f'track.model="{model}"', "joint.depth=0.0"]
    if pad_width:
        sets.append(f"track.pad_width={pad_width}")
    s = scenario.load(None, sets)
    r = monolithic.run(s)
    t, f = r.columns["time"], r.columns["F1"]
    h = s["simulation"]["step"]
    inside = t >= t[-1] - WINDOW
    frequency = s["vehicle"]["speed"] / (s["track"]["sleeper_spacing"] / s["track"]["elements_per_bay"])
    window = np.hanning(inside.sum())
    signal = f[inside] - f[inside].mean()
    amplitude = 2.0 * abs(np.sum(window * signal * np.exp(-2j * np.pi * frequency * t[inside])))
    amplitude /= window.sum()
    filtered = low_pass(f, h)[inside]
    return 100 * amplitude / r.static_wheel_load, 100 * np.ptp(filtered) / r.static_wheel_load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pad-width", type=float, default=0.15)
    args = parser.parse_args()
    widths = (0.0, args.pad_width) if HAS_PAD_WIDTH else (0.0,)
    for w in widths:
        print(f"default scenario, pad width {w} m (monolithic):")
        peaks_table(w)
    for w in widths:
        print(f"Timoshenko static point stiffness, pad width {w} m:")
        stiffness_table(w)
    for w in widths:
        for model in ("euler-bernoulli", "timoshenko"):
            a, ptp = ripple(model, w)
            print(f"level rail, {model}, pad width {w} m: F1 at V/l_e {a:.3f} % P0, "
                  f"low-passed peak-to-peak {ptp:.3f} % P0")


if __name__ == "__main__":
    main()
