"""The track in the frequency domain: point receptance of the FE track and the textbook
estimates it is checked against.

- the point receptance ``alpha(f) = N^T (K + i w C - w^2 M)^-1 N`` [m/N] (:func:`receptance`);
- the pinned-pinned frequency of the rail between sleepers, ``(pi/d)^2 sqrt(EI/m_r) / (2 pi)``,
  and its Timoshenko counterpart;
- the two-mass (rail on pad over sleeper on support) estimates of the full-track and rail-on-pad
  resonances, undamped and damped;
- the frequencies of the receptance peaks and dips above a sleeper and at mid-span.

Plain functions returning numbers; the bounds are in :data:`railjoint.verify.checks.CHECKS`.
"""
import math

import numpy as np
from scipy.linalg import solve_banded
from scipy.optimize import minimize_scalar

from railjoint_track.assembly import assemble, upper_band
from railjoint_track.mesh import TrackMesh
from railjoint_track.parameters import TrackParameters


class HarmonicTrack:
    """The FE track's dynamic stiffness ``D(w) = K + i w C - w^2 M`` in banded form.

    Assembled once (:func:`railjoint_track.assembly.assemble`); each frequency then costs one
    complex banded LU solve (LAPACK ``zgbsv`` via :func:`scipy.linalg.solve_banded`), O(n u^2)
    with half-bandwidth u = 4: about 0.3 ms for the default 811 DOFs.  ``D`` is complex symmetric,
    not Hermitian, so the general band solver is used.
    """

    def __init__(self, params: TrackParameters):
        self.params = params
        self.mesh = TrackMesh(params)
        bands = [upper_band(A) for A in assemble(params, self.mesh)]
        u = max(b.shape[0] for b in bands) - 1
        self.bandwidth = u
        self._full = []
        for b in bands:  # upper band storage -> general (u, u) band storage of the symmetric matrix
            upper = np.vstack([np.zeros((u + 1 - b.shape[0], b.shape[1])), b])
            full = np.zeros((2 * u + 1, self.mesh.size))
            full[:u + 1] = upper
            for d in range(1, u + 1):  # A[j + d, j] = A[j, j + d]
                full[u + d, :-d] = upper[u - d, d:]
            self._full.append(full)

    def receptance(self, position: float, frequencies) -> np.ndarray:
        """Complex point receptance [m/N] at ``position`` [m] for each frequency [Hz]."""
        mass, damping, stiffness = self._full
        dofs, shape = self.mesh.locate(position)
        load = np.zeros(self.mesh.size, dtype=complex)
        load[dofs] = shape
        out = np.empty(len(np.atleast_1d(frequencies)), dtype=complex)
        for k, f in enumerate(np.atleast_1d(np.asarray(frequencies, dtype=float))):
            w = 2.0 * math.pi * f
            u = solve_banded((self.bandwidth, self.bandwidth),
                             stiffness + (1j * w) * damping - (w * w) * mass, load,
                             overwrite_ab=True, check_finite=False)
            out[k] = shape @ u[dofs]
        return out


def receptance(track_params: TrackParameters, position: float, frequencies) -> np.ndarray:
    """Complex point receptance ``alpha(f)`` [m/N] of the FE track at ``position`` [m].

    Harmonic response to a unit force ``e^(i w t)`` at x, read at the same point with the same
    Hermite shape functions N(x) (``mesh.locate``)::

        (K + i w C - w^2 M) u = N(x),    alpha = N(x) . u,    w = 2 pi f

    One banded solve per frequency (:class:`HarmonicTrack`); at f = 0 it is the static
    deflection under a unit load.
    """
    return HarmonicTrack(track_params).receptance(position, frequencies)


def pinned_pinned_frequency(track_params: TrackParameters) -> float:
    """Pinned-pinned frequency ``(pi/d)^2 sqrt(EI/m_r) / (2 pi)`` [Hz].

    The first bending mode of one rail span between rigid pins d = ``sleeper_spacing`` apart
    (wavelength 2d, nodes at the sleepers); about 1.44 kHz for the default 60 kg/m rail on 0.6 m.
    """
    p = track_params
    ei = p.rail_youngs_modulus * p.rail_second_moment
    return (math.pi / p.sleeper_spacing) ** 2 * math.sqrt(ei / p.rail_mass) / (2.0 * math.pi)


def timoshenko_pinned_pinned_frequency(track_params: TrackParameters) -> float:
    """First bending frequency [Hz] of one sleeper bay as a simply supported Timoshenko span.

    With ``w = W sin(kx)``, ``psi = Psi cos(kx)``, ``k = pi/d`` (exact for simple supports), the
    equations ``m w_tt = kGA (w'' - psi')`` and ``rho I psi_tt = EI psi'' + kGA (w' - psi)`` give
    ``m rho I w^4 - (m EI k^2 + m kGA + rho I kGA k^2) w^2 + kGA EI k^4 = 0``, whose lower root
    is the bending mode (Timoshenko 1921; Han, Benaroya & Wei 1999, J. Sound Vib. 225).
    """
    p = track_params
    k = math.pi / p.sleeper_spacing
    ei, kga, m, rotary = (p.rail_youngs_modulus * p.rail_second_moment, p.rail_shear_stiffness,
                          p.rail_mass, p.rail_rotary_inertia)
    a, b, c = m * rotary, m * ei * k * k + m * kga + rotary * kga * k * k, kga * ei * k**4
    w2 = 2.0 * c / (b + math.sqrt(b * b - 4.0 * a * c))  # the small root, stably
    return math.sqrt(w2) / (2.0 * math.pi)


def _two_mass_matrices(p: TrackParameters):
    """Mass, damping, stiffness of the per-bay two-mass model, DOFs [rail, sleeper]."""
    m = np.diag([p.rail_mass * p.sleeper_spacing, p.sleeper_mass])

    def spring(pad, support):
        return np.array([[pad, -pad], [-pad, pad + support]])

    return (m, spring(p.pad_damping, p.support_damping),
            spring(p.pad_stiffness, p.support_stiffness))


def two_mass_frequencies(track_params: TrackParameters) -> dict:
    """Undamped two-mass estimates ``{"full_track": f1, "rail_on_pad": f2}`` [Hz].

    The standard two-layer picture of ballasted track (Knothe & Grassie 1993; Thompson,
    *Railway Noise and Vibration*, 2009, ch. 3): the rail mass of one sleeper bay
    ``m_r = rail_mass * d`` on the pad ``k_p`` over the sleeper mass ``m_s`` (per rail seat) on
    the support ``k_b``.  Its natural frequencies solve

        m_r m_s w^4 - (k_p m_s + (k_p + k_b) m_r) w^2 + k_p k_b = 0

    - f1, the *full-track* resonance: rail and sleeper in phase on the support,
      ``f1 ~ sqrt(k_b / (m_r + m_s)) / (2 pi)``;
    - f2, the *rail-on-pad* resonance: rail against sleeper on the pad,
      ``f2 ~ sqrt(k_p (1/m_r + 1/m_s)) / (2 pi)``.

    Why this and not an effective rail mass over the beam-on-foundation length: the per-bay
    system is the continuously supported two-layer beam (``m_r/d, k_p/d, k_b/d`` per metre) at
    wavenumber zero, i.e. its cut-on frequencies, where bending stores no energy; the point
    receptance of a long, lightly damped track peaks there (133.1 and 338.0 Hz for the default
    track; the FE peaks at 132.9 and 337.2 Hz with the damping divided by 10).  A static-shape
    reduction (``m = 3/(2 beta) (m_r + r^2 m_s/d)``, ``k = 2 k_f/beta``, as
    :func:`railjoint.formulas.jenkins_track_parameters`) gives 173 Hz: the right stiffness for a
    wheel load, but it counts bending energy that vanishes at cut-on.
    """
    m, _, k = _two_mass_matrices(track_params)
    (m_r, m_s), (k_p, k_b) = np.diag(m), (-k[0, 1], k[1, 1] + k[0, 1])
    a, b, c = m_r * m_s, k_p * m_s + (k_p + k_b) * m_r, k_p * k_b
    root = math.sqrt(b * b - 4.0 * a * c)
    w1_sq, w2_sq = 2.0 * c / (b + root), (b + root) / (2.0 * a)  # stable forms of the two roots
    return {"full_track": math.sqrt(w1_sq) / (2.0 * math.pi),
            "rail_on_pad": math.sqrt(w2_sq) / (2.0 * math.pi)}


def two_mass_damping_ratios(track_params: TrackParameters) -> dict:
    """Modal damping ratios ``{"full_track": z1, "rail_on_pad": z2}`` of the damped two-mass model.

    From the complex eigenvalues ``s`` of ``M q'' + C q' + K q = 0``: ``zeta = -Re(s)/|s|``
    (0.27 and 0.46 for the default track); None for a mode that is overdamped (no complex pair).
    """
    m, c, k = _two_mass_matrices(track_params)
    state = np.block([[np.zeros((2, 2)), np.eye(2)],
                      [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    s = np.linalg.eigvals(state)
    oscillating = s[s.imag > 0.0]
    undamped = two_mass_frequencies(track_params)
    out = {name: None for name in undamped}
    for root in oscillating:  # each complex pair goes to the mode of the nearest natural frequency
        name = min(undamped, key=lambda n: abs(math.log(abs(root) / (2 * math.pi * undamped[n]))))
        out[name] = float(-root.real / abs(root))
    return out


def two_mass_receptance(track_params: TrackParameters, frequencies) -> np.ndarray:
    """Complex rail receptance [m/N] of the damped two-mass model (force on the rail mass).

    ``alpha = [(K + i w C - w^2 M)^-1]_rail,rail`` with the 2x2 matrices of
    :func:`two_mass_frequencies` and the pad and support dampers ``c_p``, ``c_b``.
    """
    m, c, k = _two_mass_matrices(track_params)
    out = []
    for f in np.atleast_1d(np.asarray(frequencies, dtype=float)):
        w = 2.0 * math.pi * f
        d = k + 1j * w * c - w * w * m
        out.append(d[1, 1] / (d[0, 0] * d[1, 1] - d[0, 1] * d[1, 0]))
    return np.array(out)


def two_mass_peak_frequencies(track_params: TrackParameters, points: int = 400) -> dict:
    """Damped two-mass estimates: frequencies [Hz] of the peaks of ``|two_mass_receptance|``.

    ``{"full_track": f1d, "rail_on_pad": f2d}``, each None when that mode is too heavily damped
    to make a local maximum.  Damping lowers a displacement-receptance peak below the natural
    frequency (one mode alone: ``f sqrt(1 - 2 zeta^2)``), by 10 % for the default track's
    full-track mode (zeta = 0.27: 120 Hz against 133 Hz); its rail-on-pad mode (zeta = 0.46)
    leaves no peak at all.  Searched in the bands of :func:`default_bands`.
    """
    bands = default_bands(track_params)

    def magnitude(f):
        return np.abs(two_mass_receptance(track_params, f))

    return {name: _extremum(magnitude, *bands[name], "peak", points)
            for name in ("full_track", "rail_on_pad")}


def default_bands(track_params: TrackParameters) -> dict:
    """Search bands [Hz] around the estimates, split at geometric means so they do not overlap.

    With f1, f2 from :func:`two_mass_frequencies` and f_pp from :func:`pinned_pinned_frequency`:
    ``full_track = (f1/2, sqrt(f1 f2))``, ``rail_on_pad = (sqrt(f1 f2), sqrt(f2 f_pp))``,
    ``pinned_pinned = (0.8 f_pp, 1.2 f_pp)``.
    """
    est = two_mass_frequencies(track_params)
    f1, f2, fpp = est["full_track"], est["rail_on_pad"], pinned_pinned_frequency(track_params)
    return {"full_track": (0.5 * f1, math.sqrt(f1 * f2)),
            "rail_on_pad": (math.sqrt(f1 * f2), math.sqrt(f2 * fpp)),
            "pinned_pinned": (0.8 * fpp, 1.2 * fpp)}


def default_positions(track_params: TrackParameters) -> dict:
    """``{"sleeper": x_s, "midspan": x_s + d/2}`` [m], x_s the sleeper nearest the track centre."""
    d = track_params.sleeper_spacing
    x_s = (track_params.bays // 2) * d
    return {"sleeper": x_s, "midspan": x_s + 0.5 * d}


def _extremum(magnitude, low, high, kind, points, xatol=1e-3):
    """The largest interior local maximum ("peak") or smallest local minimum ("dip") of
    ``magnitude(f)`` on ``[low, high]`` [Hz], or None if there is none.

    Sampled on ``points`` log-spaced frequencies; the best sample is refined to ``xatol`` [Hz] by
    bounded Brent minimisation between its neighbours.  A maximum on the band edge is not a peak.
    """
    from scipy.signal import find_peaks  # here: importing scipy.signal takes ~0.7 s

    f = np.geomspace(low, high, points)
    sign = -1.0 if kind == "peak" else 1.0
    values = sign * np.log(magnitude(f))
    found, _ = find_peaks(-values)
    if found.size == 0:
        return None
    i = int(found[np.argmin(values[found])])
    result = minimize_scalar(lambda x: sign * math.log(abs(magnitude([x])[0])),
                             bounds=(f[i - 1], f[i + 1]), method="bounded",
                             options={"xatol": xatol})
    return float(result.x)


def receptance_peaks(track_params: TrackParameters, bands=None, positions=None,
                     points: int = 200) -> dict:
    """Peak and dip frequencies [Hz] of the FE receptance magnitude, per band and position.

    Returns ``{band: {position: {"peak": f or None, "dip": f or None}}}``.  ``bands`` maps names
    to ``(low, high)`` [Hz] (default :func:`default_bands`: ``full_track``, ``rail_on_pad``,
    ``pinned_pinned``); ``positions`` maps names to x [m] (default :func:`default_positions`:
    ``sleeper``, ``midspan``).  In a band, "peak" is the largest interior local maximum of
    ``|alpha|`` and "dip" the deepest interior local minimum (see :func:`_extremum`), refined to
    1 mHz.  What to read: the full-track and rail-on-pad resonances are peaks at both positions
    (when not overdamped); the pinned-pinned resonance is a peak at mid-span and a dip above a
    sleeper (the mode has its nodes at the sleepers).  Cost: about ``2 * 3 * (points + 30)`` solves.
    """
    model = HarmonicTrack(track_params)
    bands = default_bands(track_params) if bands is None else bands
    positions = default_positions(track_params) if positions is None else positions
    out = {}
    for band, (low, high) in bands.items():
        out[band] = {}
        for name, x in positions.items():
            def magnitude(f, x=x):
                return np.abs(model.receptance(x, f))

            out[band][name] = {kind: _extremum(magnitude, low, high, kind, points)
                               for kind in ("peak", "dip")}
    return out
