"""P1 and P2: the two force peaks of a wheel crossing a dipped joint (Jenkins et al. 1974), and the
wheel's loss of contact.  The definitions and their reasons: docs/peaks.md.

Times are measured from the moment ``t_c`` the wheel reaches the joint centre.

- **P1**, the high-frequency impact (about 0.3 ms, 500-1000 Hz): the *first significant local
  maximum* of the raw contact force in ``[t_c, t_c + 1 ms]``.  A local maximum is significant when
  its prominence (how far the force falls after it before it rises above it again or 1 ms has
  passed, whichever first) is at least ``P1_PROMINENCE`` (2 %) of its own rise above the force at
  ``t_c``, and at least ``P1_PROMINENCE_FLOOR`` (0.5 %) of the static load P0; a smaller bump is a
  shoulder on the rising flank or a numerical wiggle.  A wheel in the air at ``t_c`` (the dip's
  curvature has unloaded it) is flagged (``in_air_at_joint``): its P1, if it lands within the
  window, is its landing impact, and ``P1_note`` says so.
- **P2**, the wheelset bouncing on the track (several ms, 30-100 Hz): the largest *local maximum*
  in ``[t_c + 1 ms, t_c + 20 ms]`` of the contact force low-pass filtered by a Gaussian kernel
  ``h(t) = exp(-t^2/(2 s^2))/(s sqrt(2 pi))`` with ``s = sqrt(ln 2)/(2 pi f_c)`` (so its amplitude
  response ``exp(-2 pi^2 s^2 f^2)`` is -3 dB at ``f_c`` = ``P2_CUTOFF`` = 200 Hz), truncated at
  +-4 s and normalised to unit sum.  The kernel is never negative, so the filtered force never
  exceeds the raw maximum over the window widened by the half-width 4 s (2.65 ms at 200 Hz):
  no overshoot.  A window whose filtered force has no interior maximum (it falls from P1, or
  rises past 20 ms) has no P2.

A peak that does not exist is None, with the reason in ``P1_note``/``P2_note``: the wheel does
not reach the joint; the run ends before the peak's window does (P2 also needs the kernel's
half-width past the window); the wheel is in the air at the joint centre and through the P1
window; no significant maximum.  ``contact_loss`` says whether and when the wheel left the
rail (force 0) anywhere in the run.
"""
import math

import numpy as np

P1_WINDOW = (0.0, 1.0e-3)      # [s] after t_c
P2_WINDOW = (1.0e-3, 20.0e-3)  # [s] after t_c
P2_CUTOFF = 200.0              # [Hz] -3 dB amplitude frequency of the Gaussian low-pass
KERNEL_SIGMAS = 4.0            # the kernel is cut at +-4 standard deviations (6e-5 of its mass)
#: A local maximum of the raw force is P1 when it stands out by this fraction of its own rise
#: above the force at t_c (real first crests on the study grids fall by 6-60 % of their rise,
#: flank shoulders by 0.1-0.5 %, docs/peaks.md) ...
P1_PROMINENCE = 0.02
#: ... and by at least this fraction of the static load (the level-rail ripple's bumps fall by
#: 0.06 % of P0, the smallest real first crest, at 1 m/s, by 1.24 %).
P1_PROMINENCE_FLOOR = 5.0e-3
#: How far past a candidate P1 its fall is looked for [s].
P1_PROMINENCE_SPAN = 1.0e-3


def crossing_time(time, position, joint_position):
    """When ``position`` (increasing) reaches ``joint_position``, by linear interpolation; None if never."""
    if not position[0] <= joint_position <= position[-1]:
        return None
    return float(np.interp(joint_position, position, time))


def gaussian_sigma(cutoff: float) -> float:
    """Standard deviation [s] of the Gaussian kernel whose amplitude response is -3 dB at
    ``cutoff`` [Hz]: ``exp(-2 pi^2 s^2 f_c^2) = 1/sqrt(2)`` gives ``s = sqrt(ln 2)/(2 pi f_c)``."""
    return math.sqrt(math.log(2.0)) / (2.0 * math.pi * cutoff)


def kernel_half_width(cutoff: float = P2_CUTOFF) -> float:
    """Half-width [s] of the truncated kernel: ``KERNEL_SIGMAS`` standard deviations."""
    return KERNEL_SIGMAS * gaussian_sigma(cutoff)


def gaussian_kernel(step: float, cutoff: float = P2_CUTOFF) -> np.ndarray:
    """The kernel sampled every ``step`` [s] over +-half-width, normalised to unit sum (>= 0)."""
    sigma = gaussian_sigma(cutoff)
    n = int(math.ceil(KERNEL_SIGMAS * sigma / step))
    t = np.arange(-n, n + 1) * step
    weights = np.exp(-0.5 * (t / sigma) ** 2)
    return weights / weights.sum()


def low_pass(force, step, cutoff=P2_CUTOFF):
    """The Gaussian low-pass of a signal sampled every ``step`` [s], same length; the first and
    last half-width are averaged over the samples there are (renormalised kernel)."""
    force = np.asarray(force, dtype=float)
    kernel = gaussian_kernel(step, cutoff)
    weight = np.convolve(np.ones_like(force), kernel, mode="same")
    return np.convolve(force, kernel, mode="same") / weight


def sample_steps(time) -> np.ndarray:
    """The time each sample stands for [s]: the step to the next sample (the last: the step
    before it); with ``simulation.approach_step`` the approach's samples stand for its step."""
    time = np.asarray(time, dtype=float)
    if len(time) < 2:
        return np.zeros(len(time))
    steps = np.diff(time)
    return np.append(steps, steps[-1])


def fine_step(time) -> float:
    """The step [s] of the run's last samples (the fine step: an approach step comes first)."""
    return float(time[-1] - time[-2])


def fine_start(time) -> int:
    """The index of the first sample of the run's fine-step part (0 on an even grid; after a
    ``simulation.approach_step``, the switch): every step from there is :func:`fine_step`."""
    steps = np.diff(np.asarray(time, dtype=float))
    coarse = np.nonzero(np.abs(steps - steps[-1]) > 1e-6 * steps[-1])[0] if len(steps) else []
    return int(coarse[-1]) + 1 if len(coarse) else 0


def _on_fine_step(time, lo: int, hi: int) -> bool:
    """Whether samples ``lo..hi`` are :func:`fine_step` apart (to round-off of ``N h``)."""
    fine = fine_step(time)
    steps = np.diff(time[lo:hi + 1])
    return bool(np.all(np.abs(steps - fine) <= 1e-6 * fine))


def contact_loss(time, force) -> dict:
    """``first_time`` [s] of the first sample with zero contact force (None: never) and
    ``time_in_air`` [s]: the steps the samples with zero force stand for (:func:`sample_steps`;
    on an even grid, the step times their number)."""
    air = np.asarray(force) <= 0.0
    if not air.any():
        return {"first_time": None, "time_in_air": 0.0}
    if len(time) > 2 and fine_start(time) > 0:
        in_air = float(sample_steps(time)[air].sum())
    else:
        in_air = float(air.sum() * (float(time[1] - time[0]) if len(time) > 1 else 0.0))
    return {"first_time": float(time[int(np.argmax(air))]), "time_in_air": in_air}


def first_impact_peak(time, force, t_c: float, static_load: float):
    """``(P1, t_P1, note)``: the first significant local maximum of the raw force in the P1
    window (see the module docstring), time in s after ``t_c``; P1 None with the reason."""
    start, stop = t_c + P1_WINDOW[0], t_c + P1_WINDOW[1]
    inside = np.nonzero((time >= start) & (time <= stop))[0]
    if len(inside) < 3:
        return None, None, "the P1 window holds fewer than 3 samples"
    if not _on_fine_step(time, max(inside[0] - 1, 0), min(inside[-1] + 1, len(time) - 1)):
        return None, None, ("the P1 window is not all on the fine step (simulation.approach_step "
                            "ends too late)")
    f_c = float(np.interp(t_c, time, force))
    in_air = f_c <= 0.0
    floor = P1_PROMINENCE_FLOOR * static_load
    last = min(len(force) - 1, int(np.searchsorted(time, stop + P1_PROMINENCE_SPAN, "right")) - 1)
    for i in inside:
        if i == 0 or i >= last or not (force[i] > force[i - 1] and force[i] >= force[i + 1]):
            continue
        if _fall_after(force, i, last) >= max(P1_PROMINENCE * (force[i] - f_c), floor):
            note = None
            if in_air:
                landing = time[inside][int(np.argmax(force[inside] > 0.0))] - t_c
                note = (f"the wheel is in the air at the joint centre: P1 is its landing impact, "
                        f"back on the rail {1e3 * landing:.2f} ms after the joint centre")
            return float(force[i]), float(time[i] - t_c), note
    if in_air and not (force[inside] > 0.0).any():
        return None, None, ("the wheel is in the air at the joint centre and through the "
                            f"{1e3 * P1_WINDOW[1]:g} ms P1 window")
    return None, None, (f"no local maximum of the force in {1e3 * P1_WINDOW[0]:g}-"
                        f"{1e3 * P1_WINDOW[1]:g} ms stands out by {100 * P1_PROMINENCE:g} % of its "
                        f"rise (no impact peak)" + (" (the wheel is in the air at the joint "
                                                    "centre)" if in_air else ""))


def _fall_after(force, i: int, last: int) -> float:
    """How far the force falls after sample ``i`` before it exceeds ``force[i]`` again (searched
    up to sample ``last``)."""
    after = force[i + 1:last + 1]
    higher = np.nonzero(after > force[i])[0]
    if len(higher):
        after = after[:higher[0]]
    return float(force[i] - after.min()) if len(after) else 0.0


def low_passed_peak(time, force, t_c: float, cutoff: float = P2_CUTOFF):
    """``(P2, t_P2, note)``: the largest local maximum of the Gaussian low-passed force inside
    the P2 window (time in s after ``t_c``); P2 None with the reason.  The run must cover the
    window plus the kernel's half-width, so every filtered value used is a full-kernel average."""
    step = fine_step(time)
    kernel = gaussian_kernel(step, cutoff)
    half = len(kernel) // 2
    inside = np.nonzero((time >= t_c + P2_WINDOW[0]) & (time <= t_c + P2_WINDOW[1]))[0]
    lo, hi = inside[0] - 1, inside[-1] + 1          # one neighbour on each side
    if lo - half < 0 or hi + half >= len(force):
        return None, None, "the run does not cover the P2 window and the filter's half-width"
    if not _on_fine_step(time, lo - half, hi + half):
        return None, None, ("the P2 window and the filter's half-width are not all on the fine "
                            "step (simulation.approach_step ends too late)")
    filtered = np.convolve(force[lo - half:hi + half + 1], kernel, mode="valid")  # samples lo..hi
    interior = np.arange(1, len(filtered) - 1)
    is_max = (filtered[interior] > filtered[interior - 1]) & (filtered[interior] >= filtered[interior + 1])
    if not is_max.any():
        trend = "falls" if filtered[-1] < filtered[0] else "rises"
        return None, None, (f"the low-passed force has no maximum inside {1e3 * P2_WINDOW[0]:g}-"
                            f"{1e3 * P2_WINDOW[1]:g} ms (it {trend} through the window)")
    best = interior[is_max][int(np.argmax(filtered[interior][is_max]))]
    return float(filtered[best]), float(time[lo + best] - t_c), None


def wheel_peaks(time, force, position, joint_position, static_load=None,
                cutoff: float = P2_CUTOFF) -> dict:
    """``P1, t_P1, P1_note, P2, t_P2, P2_note, max_force, t_joint, force_before_kink,
    in_air_at_joint, contact_loss`` of one wheel [N, s after t_c].

    ``t_joint`` is ``t_c`` [s]; ``force_before_kink`` [N] the force at the last sample before it
    (the dip's curvature has unloaded the wheel there: the base of the P1/P2 increments that
    Jenkins' formulas give as P - P0, docs/formulas.md); ``static_load`` [N] (default: the force at the first sample, a
    static start) scales the P1 prominence floor; ``cutoff`` [Hz] is P2's low-pass.  A note is
    the reason a peak does not exist (None when it does; ``P1_note`` also says when P1 is a
    landing impact); ``in_air_at_joint`` is True when the force is 0 at ``t_c``.
    """
    time, force = np.asarray(time, dtype=float), np.asarray(force, dtype=float)
    static_load = float(force[0]) if static_load is None else float(static_load)
    peaks = {"P1": None, "t_P1": None, "P1_note": None, "P2": None, "t_P2": None, "P2_note": None,
             "max_force": float(force.max()), "t_joint": None, "force_before_kink": None,
             "in_air_at_joint": None,
             "contact_loss": contact_loss(time, force)}
    t_c = crossing_time(time, np.asarray(position), joint_position)
    if t_c is None:
        note = "the wheel does not reach the joint centre"
        return peaks | {"P1_note": note, "P2_note": note}
    peaks["t_joint"] = t_c
    peaks["force_before_kink"] = float(force[max(int(np.searchsorted(time, t_c, "right")) - 1, 0)])
    peaks["in_air_at_joint"] = bool(np.interp(t_c, time, force) <= 0.0)
    if time[-1] < t_c + P1_WINDOW[1]:
        peaks["P1_note"] = f"the run ends before the P1 window ({1e3 * P1_WINDOW[1]:g} ms) does"
    else:
        peaks["P1"], peaks["t_P1"], peaks["P1_note"] = first_impact_peak(time, force, t_c, static_load)
    if time[-1] < t_c + P2_WINDOW[1] + kernel_half_width(cutoff):
        peaks["P2_note"] = (f"the run ends before the P2 window ({1e3 * P2_WINDOW[1]:g} ms) and "
                            f"the filter's half-width ({1e3 * kernel_half_width(cutoff):.2f} ms) do")
    else:
        peaks["P2"], peaks["t_P2"], peaks["P2_note"] = low_passed_peak(time, force, t_c, cutoff)
    return peaks


def p2_bound(time, force, t_joint: float, cutoff: float = P2_CUTOFF) -> float:
    """The largest raw force [N] over the P2 window widened by the kernel's half-width (and one
    sample): P2 never exceeds it (docs/peaks.md)."""
    time, force = np.asarray(time), np.asarray(force)
    reach = kernel_half_width(cutoff) + 2.0 * fine_step(time)
    inside = (time >= t_joint + P2_WINDOW[0] - reach) & (time <= t_joint + P2_WINDOW[1] + reach)
    return float(force[inside].max())
