"""The contact-force predictor of the coupling (moving to the co-simulation's coupling module)."""


def predict_force(oldest: float, previous: float, last: float, accepted: int) -> float:
    """The next contact force from the last accepted ones, clipped at zero (no tension):
    quadratic extrapolation ``3 c - 3 b + a`` with three accepted values, linear ``2 c - b``
    with two, the last value with one (``accepted`` steps so far).  The clip is written as
    Python's ``max(guess, 0.0)`` evaluates it (NaN and -0.0 pass), so that the compiled copies
    (numba: the monolithic loop, the co-simulation's fast path) round the same."""
    if accepted >= 2:
        guess = 3.0 * last - 3.0 * previous + oldest
    elif accepted == 1:
        guess = 2.0 * last - previous
    else:
        guess = last
    return 0.0 if 0.0 > guess else guess
