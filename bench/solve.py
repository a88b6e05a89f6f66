"""Time the compiled banded solve ``x <- K_eff^-1 x`` of the built-in tracks (railjoint_track.kernels).

For the default scenario's two-layer track (half-bandwidth 4), the same as a three-layer one
(10), and that at 8 elements per bay (18), at the default step: the factorization
(numpy/LAPACK, once per step size) and one compiled solve, best of ``--repeat`` loops of
``--calls`` calls in this process, the copy of the right-hand side that each call needs
subtracted.  The solve's error against LAPACK's ``solveh_banded`` is printed beside it.

Run from the repository root: ``.venv/bin/python bench/solve.py [--calls 20000] [--repeat 5]``.
"""
import argparse
import dataclasses
import time

import numpy as np
from scipy.linalg import solveh_banded

from railjoint import scenario
from railjoint_track import kernels
from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters


def effective_stiffness(params: TrackParameters, h: float) -> np.ndarray:
    """K + 2/h C + 4/h^2 M of the track, LAPACK upper band storage."""
    model = TrackModel(params)
    return model._stiffness + 2.0 / h * model._damping + 4.0 / h**2 * model._mass


def best_time(function, calls: int, repeat: int) -> float:
    """Best mean time per call [s] of ``repeat`` loops of ``calls`` calls."""
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    default = scenario.load()
    h = default["simulation"]["step"]
    two_layer = scenario.track_parameters(default)
    three_layer = dataclasses.replace(two_layer, layers=3)
    fine = dataclasses.replace(three_layer, elements_per_bay=8)
    cases = [("two-layer", two_layer), ("three-layer", three_layer),
             ("three-layer, 8 elements per bay", fine)]
    print("| track | DOFs | half-bandwidth | factorize [ms] | solve [us] | error vs LAPACK |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, params in cases:
        k_eff = effective_stiffness(params, h)
        start = time.perf_counter()
        factor = kernels.factorize(k_eff)
        factorize_ms = 1e3 * (time.perf_counter() - start)
        kd, n = k_eff.shape[0] - 1, k_eff.shape[1]
        rhs = np.random.default_rng(0).standard_normal(n)
        x = rhs.copy()
        kernels.solve(*factor, x)
        error = np.abs(x - solveh_banded(k_eff, rhs)).max() / np.abs(x).max()
        copy = best_time(lambda: x.__setitem__(slice(None), rhs), args.calls, args.repeat)

        def call():
            x[:] = rhs
            kernels.solve(*factor, x)
        solve = best_time(call, args.calls, args.repeat) - copy
        print(f"| {name} | {n} | {kd} | "
              f"{factorize_ms:.2f} | {1e6 * solve:.2f} | {error:.1e} |")


if __name__ == "__main__":
    main()
