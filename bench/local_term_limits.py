"""Limits of the local-deflection term and mesh advice (the numbers of the track docstring and
docs/interface.md).

Prints:

- the first clamped-clamped frequency of one rail element of 0.15, 0.3 and 0.6 m (its own FE
  model: 64 sub-elements, both ends clamped): the quasi-static local term ``c(xi) F`` holds well
  below it;
- the leading wheel's first impact peak P1 (``railjoint.results.peaks.wheel_peaks``) of the
  default scenario with the wheel started 0.5 m before the joint (``vehicle.start_position =
  26.5``, 0.06 s, monolithic), Timoshenko rail, 1 to 32 elements per bay, point pads and 0.15 m
  pads;
- on level rail (joint depth 0), Timoshenko rail, the leading wheel's force amplitude at the
  sleeper-passing harmonics k V/s (k = 1, 2, 3, 4, 8) in % of P0 (Hann window over the last
  0.2 s of 0.3 s); at 4 elements per bay V/l_e is k = 4, at 8 it is k = 8;
- the lagged-loop gain ``max_xi c(xi) k_H(F)`` (:func:`railjoint_track.feedback.max_feedback_gain`)
  at F = 113 and 245 kN, G of the default scenario.

Run from the repository root: ``.venv/bin/python bench/local_term_limits.py`` (1-2 min).
"""
import numpy as np
import scipy.linalg as sl

from railjoint import scenario
from railjoint.results.peaks import wheel_peaks
from railjoint.solvers import monolithic
from railjoint_track.beam import (element_mass, element_stiffness, timoshenko_mass, timoshenko_phi,
                                  timoshenko_stiffness)
from railjoint_track.feedback import max_feedback_gain
from railjoint_track.parameters import TrackParameters


def clamped_frequency(length: float, beam: str, parts: int = 64) -> float:
    """First natural frequency [Hz] of a rail piece of ``length`` clamped at both ends."""
    p = TrackParameters(beam=beam)
    ei, l, n = p.rail_youngs_modulus * p.rail_second_moment, length / parts, 2 * (parts + 1)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(parts):
        d = slice(2 * e, 2 * e + 4)
        if beam == "timoshenko":
            K[d, d] += timoshenko_stiffness(ei, p.rail_shear_stiffness, l)
            M[d, d] += timoshenko_mass(p.rail_mass, p.rail_rotary_inertia,
                                       timoshenko_phi(ei, p.rail_shear_stiffness, l), l)
        else:
            K[d, d] += element_stiffness(ei, l)
            M[d, d] += element_mass(p.rail_mass, l)
    free = np.arange(2, n - 2)
    w2 = sl.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
    return float(np.sqrt(w2[0]) / (2 * np.pi))


def first_peak(elements_per_bay: int, pad_width: float) -> float:
    s = scenario.load(None, ['track.model="timoshenko"', "vehicle.start_position=26.5",
                             "simulation.duration=0.06",
                             f"track.elements_per_bay={elements_per_bay}",
                             f"track.pad_width={pad_width}"])
    c = monolithic.run(s, progress=False).columns
    return wheel_peaks(c["time"], c["F1"], c["x1"], s["joint"]["position"])["P1"]


def harmonics(elements_per_bay: int, pad_width: float) -> list[float]:
    s = scenario.load(None, ['track.model="timoshenko"', "joint.depth=0.0",
                             "simulation.duration=0.3",
                             f"track.elements_per_bay={elements_per_bay}",
                             f"track.pad_width={pad_width}"])
    r = monolithic.run(s, progress=False)
    t, f = r.columns["time"], r.columns["F1"]
    inside = t >= t[-1] - 0.2
    window = np.hanning(inside.sum())
    signal = window * (f[inside] - f[inside].mean())
    base = s["vehicle"]["speed"] / s["track"]["sleeper_spacing"]
    return [100 * 2 * abs(np.sum(signal * np.exp(-2j * np.pi * k * base * t[inside])))
            / window.sum() / r.static_wheel_load for k in (1, 2, 3, 4, 8)]


def main() -> None:
    for length in (0.15, 0.3, 0.6):
        print(f"clamped element {length} m: first frequency Timoshenko "
              f"{clamped_frequency(length, 'timoshenko'):.0f} Hz, Euler-Bernoulli "
              f"{clamped_frequency(length, 'euler-bernoulli'):.0f} Hz")
    for pad_width in (0.0, 0.15):
        row = {n: first_peak(n, pad_width) for n in (1, 2, 4, 8, 16, 32)}
        print(f"Timoshenko, pad width {pad_width} m, first impact peak P1 [kN]: "
              + "  ".join(f"{n}/bay {v / 1e3:.2f}" for n, v in row.items()))
    for n, pad_width in ((4, 0.0), (16, 0.0), (4, 0.15), (8, 0.15), (16, 0.15), (32, 0.15)):
        print(f"level rail, Timoshenko, {n:2d}/bay, pad width {pad_width} m: F1 at k V/s, "
              "k = 1, 2, 3, 4, 8 [% P0]: " + "  ".join(f"{a:.4f}" for a in harmonics(n, pad_width)))
    g = scenario.DEFAULTS["contact"]["hertz_constant"]
    for beam in ("timoshenko", "euler-bernoulli"):
        for n in (1, 2, 4, 8):
            p = TrackParameters(beam=beam, elements_per_bay=n)
            print(f"lagged-loop gain c k_H, {beam}, {n}/bay: " + ", ".join(
                f"{max_feedback_gain(p, g, f):.3f} at {f / 1e3:.0f} kN" for f in (113e3, 245e3)))


if __name__ == "__main__":
    main()
