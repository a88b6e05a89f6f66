"""Checks of the track variants: the Timoshenko rail (Friedman & Kosmatka's interdependent
interpolation element) and Zhai's three-layer ballast model, each against an independent result.
The default two-layer Euler-Bernoulli track is checked in tests/physics/test_track.py and
tests/verify/test_receptance.py."""
import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg as sl

from railjoint.verify import receptance as checks
from railjoint.verify.checks import TOLERANCES
from railjoint_track import TrackMesh, TrackModel, TrackParameters, assemble, check_track_parameters
from railjoint_track.beam import (element_mass, element_stiffness, hermite_shape, timoshenko_mass,
                                  timoshenko_phi, timoshenko_rotation_shape, timoshenko_shape,
                                  timoshenko_stiffness)
from railjoint_track.parameters import BEAMS, LAYERS

P = 1.0e5  # [N] point load (about one wheel load)
DEFAULT = TrackParameters()
VARIANTS = [(beam, layers) for beam in BEAMS for layers in LAYERS]
VARIANT_IDS = [f"{beam}-{layers}layers" for beam, layers in VARIANTS]
COARSE = dict(bays=10, elements_per_bay=2, monitor_position=3.0)  # 6 m, fast

#: The default rail: EI [N m^2], kappa G A [N], m [kg/m], rho I [kg m]
EI = DEFAULT.rail_youngs_modulus * DEFAULT.rail_second_moment
KGA = DEFAULT.rail_shear_stiffness
MASS = DEFAULT.rail_mass
ROTARY = DEFAULT.rail_rotary_inertia
LENGTH = 0.15  # [m] element length at 4 elements per 0.6 m bay (Phi = 14.5: shear dominates)


def variant(beam, layers, **kwargs) -> TrackParameters:
    return TrackParameters(beam=beam, layers=layers, **kwargs)


def undamped(p: TrackParameters) -> TrackParameters:
    return dataclasses.replace(p, pad_damping=0.0, support_damping=0.0, ballast_damping=0.0,
                               subgrade_damping=0.0, ballast_shear_damping=0.0)


# --------------------------------------------------------------------------------------------
# The Timoshenko element
# --------------------------------------------------------------------------------------------

def _polynomials(function, degree, length):
    """The shape functions ``function(xi)`` as exact polynomials in x (fit through degree + 1
    points: they are polynomials of that degree)."""
    xs = np.linspace(0.0, length, degree + 1)
    values = np.array([function(x / length) for x in xs])
    return [np.polynomial.Polynomial.fit(xs, values[:, i], degree, domain=[0, length],
                                         window=[0, length]) for i in range(4)]


def test_timoshenko_matrices_are_the_galerkin_integrals():
    # K = int EI N_psi'^T N_psi' + kGA (N_w' - N_psi)^T (N_w' - N_psi) dx and
    # M = int m N_w^T N_w + rho I N_psi^T N_psi dx with the element's own shape functions (cubic
    # w, quadratic psi): 4-point Gauss is exact for these degree-<=6 integrands, so the closed
    # forms must agree to round-off (1e-12 of the largest entry).
    phi = timoshenko_phi(EI, KGA, LENGTH)
    w = _polynomials(lambda xi: timoshenko_shape(xi, LENGTH, phi), 3, LENGTH)
    psi = _polynomials(lambda xi: timoshenko_rotation_shape(xi, LENGTH, phi), 2, LENGTH)
    g, wts = np.polynomial.legendre.leggauss(4)
    x = 0.5 * LENGTH * (g + 1.0)
    wts = 0.5 * LENGTH * wts
    nw = np.array([f(x) for f in w])
    npsi = np.array([f(x) for f in psi])
    gamma = np.array([f.deriv()(x) for f in w]) - npsi
    dpsi = np.array([f.deriv()(x) for f in psi])
    k_ref = EI * (dpsi * wts) @ dpsi.T + KGA * (gamma * wts) @ gamma.T
    m_ref = MASS * (nw * wts) @ nw.T + ROTARY * (npsi * wts) @ npsi.T
    k, m = timoshenko_stiffness(EI, KGA, LENGTH), timoshenko_mass(MASS, ROTARY, phi, LENGTH)
    np.testing.assert_allclose(k, k_ref, rtol=0, atol=1e-12 * np.abs(k_ref).max())
    np.testing.assert_allclose(m, m_ref, rtol=0, atol=1e-12 * np.abs(m_ref).max())
    for a in (k, m):
        np.testing.assert_allclose(a, a.T, rtol=0, atol=1e-15 * np.abs(a).max())


def test_timoshenko_shapes_solve_the_static_beam_equations():
    # The interdependent interpolation: each shape function is an exact static solution,
    # EI psi'' + kGA (w' - psi) = 0 with constant shear strain (identities of the polynomials,
    # so round-off only), and the nodal values are reproduced at the ends.
    phi = timoshenko_phi(EI, KGA, LENGTH)
    w = _polynomials(lambda xi: timoshenko_shape(xi, LENGTH, phi), 3, LENGTH)
    psi = _polynomials(lambda xi: timoshenko_rotation_shape(xi, LENGTH, phi), 2, LENGTH)
    x = np.linspace(0.0, LENGTH, 7)
    for i in range(4):
        gamma = w[i].deriv()(x) - psi[i](x)
        scale = abs(KGA * gamma).max()
        assert np.abs(EI * psi[i].deriv(2)(x) + KGA * gamma).max() < 1e-9 * scale
        assert np.ptp(gamma) < 1e-9 * np.abs(gamma).max()
    np.testing.assert_allclose(timoshenko_shape(0.0, LENGTH, phi), [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(timoshenko_shape(1.0, LENGTH, phi), [0, 0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(timoshenko_rotation_shape(0.0, LENGTH, phi), [0, 1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(timoshenko_rotation_shape(1.0, LENGTH, phi), [0, 0, 0, 1], atol=1e-15)
    # rigid motions cost no energy: translation and a rotation (w = x - l/2, psi = 1, no shear)
    k = timoshenko_stiffness(EI, KGA, LENGTH)
    for mode in ([1.0, 0.0, 1.0, 0.0], [-LENGTH / 2, 1.0, LENGTH / 2, 1.0]):
        assert np.abs(k @ mode).max() < 1e-12 * np.abs(k).max()
    assert np.sum(np.linalg.eigvalsh(k) > 1e-9 * np.abs(k).max()) == 2


def test_timoshenko_element_tends_to_euler_bernoulli():
    # As kappa G A grows, Phi = 12 EI/(kGA l^2) -> 0 and the element becomes the Hermite one:
    # stiffness, mass (without rotary inertia, which the Euler-Bernoulli rail has not) and shape
    # functions differ by O(Phi).  At kGA = 1e12 x the rail's Phi is 1.5e-11, so the matrices
    # agree to ~1e-10 relative (asserted 1e-9), and on the way the difference falls like Phi.
    k_eb, m_eb = element_stiffness(EI, LENGTH), element_mass(MASS, LENGTH)
    differences = []
    for factor in (1e3, 1e6, 1e9, 1e12):
        shear = KGA * factor
        phi = timoshenko_phi(EI, shear, LENGTH)
        dk = np.abs(timoshenko_stiffness(EI, shear, LENGTH) - k_eb).max() / np.abs(k_eb).max()
        dm = np.abs(timoshenko_mass(MASS, 0.0, phi, LENGTH) - m_eb).max() / np.abs(m_eb).max()
        ds = max(np.abs(timoshenko_shape(xi, LENGTH, phi) - hermite_shape(xi, LENGTH)).max()
                 for xi in np.linspace(0.0, 1.0, 11))
        differences.append((phi, dk, dm, ds))
    phi, dk, dm, ds = differences[-1]
    assert max(dk, dm, ds) < 1e-9
    for (phi_a, *a), (phi_b, *b) in zip(differences[:-2], differences[1:-1]):
        for x, y in zip(a, b):  # O(Phi): 1000x smaller Phi, 1000x smaller difference (+-20 %)
            assert 0.8 < (x / y) / (phi_a / phi_b) < 1.2
    # The rotary-inertia part tends to the classical Euler-Bernoulli rotary inertia matrix
    # rho I/(30 l) [[36, 3l, -36, 3l], [3l, 4l^2, -3l, -l^2], ...] (Przemieniecki 1968).
    l = LENGTH
    eb_rotary = ROTARY / (30.0 * l) * np.array([[36, 3 * l, -36, 3 * l],
                                                [3 * l, 4 * l**2, -3 * l, -l**2],
                                                [-36, -3 * l, 36, -3 * l],
                                                [3 * l, -l**2, -3 * l, 4 * l**2]])
    phi = timoshenko_phi(EI, KGA * 1e12, l)
    rotary = timoshenko_mass(MASS, ROTARY, phi, l) - timoshenko_mass(MASS, 0.0, phi, l)
    np.testing.assert_allclose(rotary, eb_rotary, rtol=0, atol=1e-9 * np.abs(eb_rotary).max())


def _simply_supported_frequency(elements: int, span: float) -> float:
    """Lowest bending frequency [Hz] of a simply supported span of the default Timoshenko rail
    meshed with ``elements`` elements (w = 0 at both ends, psi free: M = EI psi' = 0)."""
    l = span / elements
    phi = timoshenko_phi(EI, KGA, l)
    ke, me = timoshenko_stiffness(EI, KGA, l), timoshenko_mass(MASS, ROTARY, phi, l)
    n = 2 * (elements + 1)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(elements):
        block = slice(2 * e, 2 * e + 4)
        K[block, block] += ke
        M[block, block] += me
    free = [i for i in range(n) if i not in (0, n - 2)]
    lam = sl.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True,
                  subset_by_index=[0, 0])[0]
    return math.sqrt(lam) / (2.0 * math.pi)


def timoshenko_simply_supported(span: float) -> float:
    """First bending frequency [Hz] of a simply supported Timoshenko span of the default rail
    (the frequency equation in :func:`railjoint.verify.receptance.timoshenko_pinned_pinned_frequency`)."""
    return checks.timoshenko_pinned_pinned_frequency(dataclasses.replace(DEFAULT, sleeper_spacing=span))


def test_simply_supported_timoshenko_beam_converges_to_the_frequency_equation():
    # A 0.6 m span (one sleeper bay): analytic 1070.9 Hz, against 1442.1 Hz for Euler-Bernoulli
    # (shear and rotary inertia lower it by 26 %).  The consistent-mass FE model is a Rayleigh-Ritz
    # approximation, so its frequency is an upper bound that decreases monotonically with the mesh;
    # the interdependent element converges at second order here (its shape functions are exact
    # statically, not dynamically; Phi is large): measured errors 4.2 %, 1.03 %, 0.26 %, 0.064 %,
    # 0.016 % at 2..32 elements, successive ratios 4.05, 4.02, 4.01, 4.00 (asserted 3.5..4.5).
    span = 0.6
    exact = timoshenko_simply_supported(span)
    assert exact == pytest.approx(1070.88, abs=0.01)
    assert exact < 0.75 * checks.pinned_pinned_frequency(DEFAULT)
    errors = [_simply_supported_frequency(n, span) / exact - 1.0 for n in (2, 4, 8, 16, 32)]
    assert all(e > 0.0 for e in errors)
    assert all(3.5 < a / b < 4.5 for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 2e-4


# --------------------------------------------------------------------------------------------
# Track pinned-pinned frequency from the receptance
# --------------------------------------------------------------------------------------------

def _pinned_pinned_peak(p: TrackParameters) -> float:
    # One band covering both theories (the checks' default band is built around the
    # Euler-Bernoulli formula, 1154-1730 Hz, and would miss the Timoshenko peak).
    return checks.receptance_peaks(p, bands={"pp": (800.0, 1800.0)},
                                   positions={"midspan": 27.3})["pp"]["midspan"]["peak"]


def test_pinned_pinned_frequency_euler_bernoulli_and_timoshenko():
    # The default track at 0.6 m bays, 4 elements per bay.  Euler-Bernoulli: the peak at
    # mid-span sits at the rigid-pin formula (pi/d)^2 sqrt(EI/m)/2pi = 1442.1 Hz (measured
    # 1442.9 Hz, +0.05 %; tests/verify/test_receptance.py).  Timoshenko (kappa = 0.4, G = E/2.6,
    # A = 7.686e-3 m^2): measured 1081.8 Hz, against 1070.9 Hz for a simply supported Timoshenko
    # span (the same rigid-pin idealisation, with shear and rotary inertia); the +1.0 % is the
    # 4-element mesh (the lone span above gives the same +1.03 % at 4 elements; 8 elements per
    # bay give 1073.5 Hz, +0.24 %).  2 % tolerance as for Euler-Bernoulli: it admits the mesh
    # and the elastic pads and rejects a missing shear or rotary term (+2 % without rotary
    # inertia, +35 % for Euler-Bernoulli).  The issue quotes "near 1.05 kHz": that is kappa ~ 0.36
    # (analytic 1050 Hz); the defaults here give 1.07-1.08 kHz.
    eb = _pinned_pinned_peak(DEFAULT)
    timoshenko = _pinned_pinned_peak(dataclasses.replace(DEFAULT, beam="timoshenko"))
    assert eb == pytest.approx(checks.pinned_pinned_frequency(DEFAULT), rel=TOLERANCES["pinned_pinned"])
    assert timoshenko == pytest.approx(timoshenko_simply_supported(DEFAULT.sleeper_spacing),
                                       rel=TOLERANCES["timoshenko_pinned_pinned"])
    assert 1000.0 < timoshenko < 1100.0 and 1400.0 < eb < 1480.0
    # The mode has its nodes at the sleepers, so the substructure barely matters: the three-layer
    # track has the same peak (measured difference < 1e-3 Hz; 0.1 % asserted).
    three = _pinned_pinned_peak(dataclasses.replace(DEFAULT, beam="timoshenko", layers=3))
    assert three == pytest.approx(timoshenko, rel=1e-3)


@pytest.mark.parametrize("beam, layers", VARIANTS, ids=VARIANT_IDS)
def test_zero_frequency_receptance_is_the_static_deflection(beam, layers):
    # checks.receptance (complex band LU of K + i w C - w^2 M, with mesh.locate's shape
    # functions) at 0 Hz against set_static (real band Cholesky of K): round-off, 1e-9.
    p = variant(beam, layers, **COARSE)
    model = TrackModel(p)
    model.set_static([3.13], [1.0])
    alpha = checks.receptance(p, 3.13, [0.0])[0]
    assert alpha.real == pytest.approx(model.rail_displacement(3.13), rel=TOLERANCES["static_receptance"])


# --------------------------------------------------------------------------------------------
# The three-layer track under static loads
# --------------------------------------------------------------------------------------------

def _layers(model):
    u, mesh = model.state[0], model.mesh
    return (u[mesh.deflection_dofs[mesh.sleeper_nodes]], u[mesh.sleeper_dofs],
            u[mesh.ballast_dofs])


@pytest.mark.parametrize("beam", BEAMS)
def test_three_layer_stiff_rail_deflects_uniformly(beam):
    # A (nearly) rigid rail with free ends under a central load sinks uniformly: each of the n
    # sleepers carries P/n through pad, ballast and subgrade in series, so the rail sits at
    # P/(n k_series), the sleeper at P/n (1/k_b + 1/k_f), the ballast mass at P/(n k_f), and the
    # shear coupling (default, on) carries nothing.  EI (and G) x 1e7: the rail's remaining
    # flexibility leaves 6e-6 (it falls as 1/EI: 6e-5 at x 1e6, checked), well above round-off.
    n = COARSE["bays"] + 1
    results = {}
    for scale in (1e6, 1e7):
        p = variant(beam, 3, **COARSE, rail_youngs_modulus=DEFAULT.rail_youngs_modulus * scale,
                    rail_shear_modulus=DEFAULT.rail_shear_modulus * scale)
        model = TrackModel(p)
        model.set_static([3.0], [P])
        results[scale] = _layers(model)
    kp, kb, kf = p.pad_stiffness, p.ballast_stiffness, p.subgrade_stiffness
    series = 1.0 / (1.0 / kp + 1.0 / kb + 1.0 / kf)
    expected = (P / (n * series), P / n * (1.0 / kb + 1.0 / kf), P / (n * kf))
    errors = {s: [np.abs(got / ref - 1.0).max() for got, ref in zip(r, expected)]
              for s, r in results.items()}
    assert max(errors[1e7]) < 2e-5
    for coarse, fine in zip(errors[1e6], errors[1e7]):
        assert 8.0 < coarse / fine < 12.0
    ballast = results[1e7][2]
    shear = p.ballast_shear_stiffness * np.abs(np.diff(ballast)).max()
    assert shear < 1e-4 * P / n


def _ballast_chain(n, loaded, kf, kw):
    """Ballast displacements [m] of n masses on k_f, neighbours joined by k_w, P on one."""
    t = np.diag(np.full(n, kf + 2.0 * kw))
    t[0, 0] = t[-1, -1] = kf + kw
    for i in range(n - 1):
        t[i, i + 1] = t[i + 1, i] = -kw
    load = np.zeros(n)
    load[loaded] = P
    return np.linalg.solve(t, load)


@pytest.mark.parametrize("beam", BEAMS)
def test_three_layer_shear_coupling_spreads_the_load(beam):
    # Two sleepers, one rail element with free ends, the load above sleeper 0.  A single free-free
    # element is a mechanism for any pair of end deflections (rigid translation and rotation), so
    # the rail carries nothing to sleeper 1: its pad and ballast spring are unloaded and all of P
    # goes through pad 0 and ballast spring 0 into ballast mass 0, which the shear spring k_w ties
    # to ballast mass 1.  By hand:
    #   z_b0 = P (k_f + k_w) / (k_f (k_f + 2 k_w)),  z_b1 = P k_w / (k_f (k_f + 2 k_w)),
    #   z_s0 = z_b0 + P/k_b,  z_r0 = z_s0 + P/k_p,  z_r1 = z_s1 = z_b1.
    # Exact for any EI: round-off only (1e-12 of z_r0).
    p = variant(beam, 3, bays=1, elements_per_bay=1, monitor_position=0.0)
    model = TrackModel(p)
    model.set_static([0.0], [P])
    rail, sleeper, ballast = _layers(model)
    kp, kb, kf, kw = (p.pad_stiffness, p.ballast_stiffness, p.subgrade_stiffness,
                      p.ballast_shear_stiffness)
    zb0 = P * (kf + kw) / (kf * (kf + 2.0 * kw))
    zb1 = P * kw / (kf * (kf + 2.0 * kw))
    tol = 1e-12 * (zb0 + P / kb + P / kp)
    np.testing.assert_allclose(ballast, [zb0, zb1], rtol=0, atol=tol)
    np.testing.assert_allclose(sleeper, [zb0 + P / kb, zb1], rtol=0, atol=tol)
    np.testing.assert_allclose(rail, [zb0 + P / kb + P / kp, zb1], rtol=0, atol=tol)
    assert zb1 > 0.4 * zb0  # the coupling really carries load (z_b1 = 0.50 z_b0 here)

    # Seven sleepers, a very flexible rail (EI x 1e-10: it passes on ~1e-9 of the load), load at
    # the middle sleeper: the ballast masses then form a chain on the subgrade, solved here as a
    # 7x7 tridiagonal system independent of the FE assembly; the unloaded sleepers and rail
    # nodes hang on unloaded springs and move with their ballast mass.  Measured agreement 7e-10
    # of the rail deflection, asserted 1e-8.  Without the coupling only the loaded column moves.
    for shear in (p.ballast_shear_stiffness, 0.0):
        q = variant(beam, 3, bays=6, elements_per_bay=2, monitor_position=0.0,
                    rail_youngs_modulus=DEFAULT.rail_youngs_modulus * 1e-10,
                    ballast_shear_stiffness=shear)
        model = TrackModel(q)
        model.set_static([1.8], [P])
        rail, sleeper, ballast = _layers(model)
        zb = _ballast_chain(7, 3, kf, shear)
        zs, zr = zb.copy(), zb.copy()
        zs[3] += P / kb
        zr[3] += P / kb + P / kp
        tol = 1e-8 * zr[3]
        for got, ref in ((ballast, zb), (sleeper, zs), (rail, zr)):
            np.testing.assert_allclose(got, ref, rtol=0, atol=tol)
        if shear == 0.0:
            assert np.abs(np.delete(ballast, 3)).max() < tol
        else:
            assert ballast[2] > 0.3 * ballast[3]  # 0.39 of the loaded one


# --------------------------------------------------------------------------------------------
# Assembly, bandwidth, parameters
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("beam, layers", VARIANTS, ids=VARIANT_IDS)
def test_assembly_total_mass_and_ground_springs(beam, layers):
    # Rigid vertical translation of every mass: kinetic energy gives the total mass, and only the
    # springs to the ground are stretched (support, or subgrade under the ballast masses).  The
    # rotary inertia of the Timoshenko rail does not enter (psi = 0).  Sums of positive numbers:
    # round-off only.
    p = variant(beam, layers, bays=12, elements_per_bay=3, monitor_position=3.0)
    mesh = TrackMesh(p)
    M, C, K = assemble(p, mesh)
    t = np.zeros(mesh.size)
    t[mesh.deflection_dofs] = t[mesh.sleeper_dofs] = 1.0
    t[mesh.ballast_dofs] = 1.0
    total = p.rail_mass * p.length + (p.bays + 1) * p.sleeper_mass
    ground = p.support_stiffness
    if layers == 3:
        total += (p.bays + 1) * p.ballast_mass
        ground = p.subgrade_stiffness
        assert mesh.ballast_dofs.size == p.bays + 1
        np.testing.assert_array_equal(mesh.ballast_dofs, mesh.sleeper_dofs + 1)
    else:
        assert mesh.ballast_dofs.size == 0
    assert t @ M @ t == pytest.approx(total, rel=1e-13)
    expected = np.zeros(mesh.size)
    expected[mesh.ballast_dofs if layers == 3 else mesh.sleeper_dofs] = ground
    np.testing.assert_allclose(K @ t, expected, rtol=0, atol=1e-9 * ground)
    for a in (M, C, K):
        assert np.array_equal(a, a.T)
    np.linalg.cholesky(K)
    np.linalg.cholesky(M)


@pytest.mark.parametrize("epb, shear, bandwidth", [(4, True, 10), (4, False, 5), (2, True, 6),
                                                   (1, True, 5), (1, False, 5)])
def test_three_layer_bandwidth(epb, shear, bandwidth):
    # DOFs node by node with the ballast right after its sleeper: the rail element spans w_i to
    # psi_(i+1) (5 apart at a sleeper node); the shear coupling joins ballast DOFs one bay apart
    # (2 epb + 2); with zero shear stiffness and damping it is dropped and the band stays at 5.
    kwargs = {} if shear else dict(ballast_shear_stiffness=0.0, ballast_shear_damping=0.0)
    for beam in BEAMS:
        p = variant(beam, 3, bays=6, elements_per_bay=epb, monitor_position=1.0, **kwargs)
        assert TrackModel(p).bandwidth == bandwidth
    assert TrackModel(TrackParameters(beam="timoshenko", bays=6, elements_per_bay=epb,
                                      monitor_position=1.0)).bandwidth == 4


def test_default_variant_fields_reproduce_the_default_track():
    # Spelling out the defaults (and changing only fields the default model does not use) gives
    # bit-identical matrices.
    p = TrackParameters(bays=8, elements_per_bay=3, monitor_position=2.0)
    q = dataclasses.replace(p, beam="euler-bernoulli", layers=2, rail_area=1.0,
                            ballast_stiffness=1.0, ballast_shear_stiffness=0.0)
    for a, b in zip(assemble(p, TrackMesh(p)), assemble(q, TrackMesh(q))):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("field, value, message", [
    ("beam", "euler", "beam must be one of euler-bernoulli, timoshenko"),
    ("layers", 4, "layers must be one of 2, 3"),
    ("rail_shear_modulus", 0.0, "rail_shear_modulus must be > 0"),
    ("rail_area", -1.0, "rail_area must be > 0"),
    ("rail_shear_coefficient", 1.5, "rail_shear_coefficient must lie in (0, 1]"),
    ("rail_shear_coefficient", 0.0, "rail_shear_coefficient must lie in (0, 1]"),
    ("ballast_mass", 0.0, "ballast_mass must be > 0"),
    ("ballast_stiffness", 0.0, "ballast_stiffness must be > 0"),
    ("subgrade_stiffness", -1.0, "subgrade_stiffness must be > 0"),
    ("ballast_damping", -1.0, "ballast_damping must be >= 0"),
    ("subgrade_damping", -1.0, "subgrade_damping must be >= 0"),
    ("ballast_shear_stiffness", -1.0, "ballast_shear_stiffness must be >= 0"),
    ("ballast_shear_damping", -1.0, "ballast_shear_damping must be >= 0"),
])
def test_parameter_check_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_track_parameters(dataclasses.replace(DEFAULT, **{field: value}))


def test_parameter_check_variants():
    for beam, layers in VARIANTS:
        check_track_parameters(variant(beam, layers))
    # the three-layer model does not use the two-layer support ...
    check_track_parameters(TrackParameters(layers=3, support_stiffness=0.0, support_damping=-1.0))
    # ... which the two-layer model still requires
    with pytest.raises(ValueError, match="support_stiffness must be > 0"):
        check_track_parameters(TrackParameters(support_stiffness=0.0))
    # zero shear coupling and zero damping are allowed
    check_track_parameters(undamped(TrackParameters(layers=3, ballast_shear_stiffness=0.0)))


# --------------------------------------------------------------------------------------------
# Time stepping
# --------------------------------------------------------------------------------------------

def _energy(M, K, f, u, v):
    return 0.5 * v @ M @ v + 0.5 * u @ K @ u - f @ u


@pytest.mark.parametrize("beam, layers", VARIANTS, ids=VARIANT_IDS)
def test_newmark_conserves_energy_undamped(beam, layers):
    # Average acceleration conserves E = 1/2 v'Mv + 1/2 u'Ku - f'u exactly for a linear undamped
    # system under a constant load (u1 - u0 = h/2 (v0 + v1), v1 - v0 = h/2 (a0 + a1)), whatever
    # M and K: only round-off remains.  From the static state of another load, 3000 steps of
    # 1e-4 s; measured drift 3e-13..2e-12 of the energy swing, so 1e-10 bounds the round-off
    # with a 50x margin (as tests/physics/test_track.py).
    p = undamped(variant(beam, layers, **COARSE))
    model = TrackModel(p)
    M, C, K = assemble(p, model.mesh)
    assert not C.any()
    model.set_static([2.0], [P])
    positions, forces = [3.1, 4.05], [P, 0.6 * P]
    f = model.load_vector(positions, forces)
    model.state[2] = np.linalg.solve(M, f - K @ model.state[0])
    model.state_id = -1
    energies, kinetic = [], []
    for _ in range(3000):
        model.step(1.0e-4, positions, forces)
        u, v = model.state[0], model.state[1]
        energies.append(_energy(M, K, f, u, v))
        kinetic.append(0.5 * v @ M @ v)
    energies = np.array(energies)
    swing = np.abs(energies).max()
    assert np.abs(energies - energies[0]).max() < 1e-10 * swing
    assert max(kinetic) > 0.1 * swing  # it really oscillated


@pytest.mark.parametrize("beam, layers", VARIANTS, ids=VARIANT_IDS)
def test_step_matches_dense_newmark_reference(beam, layers):
    # One step from a random state against a dense solve of the Newmark equations (round-off,
    # 1e-9 of the largest entry) and the end-of-step equilibrium M a1 + C v1 + K u1 = f1.
    p = variant(beam, layers, **COARSE)
    h = 2.0e-5
    M, C, K = assemble(p, TrackMesh(p))
    model = TrackModel(p)
    model.set_static([2.0, 3.8], [P, 0.9 * P])
    rng = np.random.default_rng(7)
    model.state[1] = rng.normal(scale=1e-2, size=model.mesh.size)
    model.state[2] = rng.normal(scale=1.0, size=model.mesh.size)
    model.state_id = -1
    u0, v0, a0 = (x.copy() for x in model.state)
    positions, forces = [2.05, 3.83], [1.1 * P, 0.8 * P]
    f1 = model.load_vector(positions, forces)
    rhs = f1 + M @ (4 / h**2 * u0 + 4 / h * v0 + a0) + C @ (2 / h * u0 + v0)
    u1 = np.linalg.solve(K + 2 / h * C + 4 / h**2 * M, rhs)
    a1 = 4 / h**2 * (u1 - u0) - 4 / h * v0 - a0
    v1 = v0 + h / 2 * (a0 + a1)
    out = model.step(h, positions, forces)
    for got, ref in zip(model.state, (u1, v1, a1)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    residual = M @ model.state[2] + C @ model.state[1] + K @ model.state[0] - f1
    assert np.abs(residual).max() < 1e-8 * np.abs(K @ model.state[0]).max()
    # The returned points use the beam's own shape functions: the rail under each wheel, the
    # monitor point and the sleeper DOF (not the ballast DOF) nearest it.
    for j, x in enumerate(positions):
        # the rail under the wheel with its local deflection c(xi) F (railjoint_track.beam)
        assert out[0, j] == pytest.approx(model.rail_displacement(x, forces[j]), rel=1e-13)
        assert out[1, j] == pytest.approx(model.rail_response(x)[1], rel=1e-12)
    z_mon, a_mon, z_sleeper, a_sleeper = model.monitors()
    assert (out[0, 2], out[2, 2]) == pytest.approx((z_mon, a_mon), rel=1e-12)
    sleeper = model.mesh.sleeper_dofs[5]  # the sleeper at 3.0 m
    assert (z_sleeper, a_sleeper) == (model.state[0, sleeper], model.state[2, sleeper])
    assert out[0, 3] == z_sleeper and out[2, 3] == a_sleeper


@pytest.mark.parametrize("beam, layers", VARIANTS, ids=VARIANT_IDS)
def test_step_response_is_the_affine_step(beam, layers):
    # step_response/point_response against the step itself: u1 = u_free + F @ influence, and the
    # point rows are N(x) . (those vectors) with the Timoshenko shape functions where they apply
    # (round-off, 1e-12).
    p = variant(beam, layers, **COARSE)
    h = 2.0e-5
    model = TrackModel(p)
    model.set_static([2.0, 3.8], [P, P])
    model.step(h, [2.0, 3.8], [1.2 * P, 0.7 * P])
    saved, saved_id = model.state.copy(), model.state_id
    positions, forces = [2.07, 3.91], [0.9 * P, 1.3 * P]
    u_free, influence = (a.copy() for a in model.step_response(h, positions))
    points = model.point_response(h, positions).copy()
    for j, x in enumerate(positions):
        dofs, shape = model.mesh.locate(x)
        assert points[3, j] == pytest.approx(shape @ u_free[dofs], rel=1e-12, abs=1e-18)
        for i in range(2):
            assert points[4 + i, j] == pytest.approx(shape @ influence[i, dofs], rel=1e-12)
    model.state[:] = saved
    model.state_id = saved_id
    model.step(h, positions, forces)
    u1 = u_free + np.asarray(forces) @ influence
    np.testing.assert_allclose(model.state[0], u1, rtol=0, atol=1e-12 * np.abs(u1).max())
    for j, x in enumerate(positions):
        zr = points[3, j] + forces[0] * points[4, j] + forces[1] * points[5, j]
        assert model.rail_displacement(x) == pytest.approx(zr, rel=1e-12)
        assert model.local_compliance[j] == model.mesh.local_compliance(x) > 0.0


@pytest.mark.parametrize("beam, layers", VARIANTS, ids=VARIANT_IDS)
def test_constant_load_settles_to_set_static(beam, layers):
    # Stepping from rest under a suddenly applied constant load, the damped track rings down to
    # the static deflection of set_static.  The slowest decay is the full-track mode on two
    # layers (zeta 0.27 at 133 Hz, e-folding 4.4 ms) and the ballast-on-subgrade modes on three
    # (52-61 Hz, zeta 0.07-0.10, e-folding up to 46 ms); the load sits above a sleeper so the
    # barely damped pinned-pinned mode (nodes at the sleepers) is not excited.  Compared are the
    # translations (rail, sleepers, ballast [m]); the rotations also carry stiff, lightly damped
    # rail modes that the trapezoidal rule (not L-stable) hardly damps at h = 1e-4 s.  After
    # 0.5 s (11 of the slowest e-foldings) the measured remainder is <= 3e-6 of the static
    # deflection (asserted 2e-5).  The static state itself is a fixed point of the step to
    # round-off (1e-10).
    p = variant(beam, layers, **COARSE)
    positions, forces = [3.0], [P]
    static = TrackModel(p)
    static.set_static(positions, forces)
    u_static = static.state[0].copy()
    mesh = static.mesh
    translations = np.concatenate([mesh.deflection_dofs, mesh.sleeper_dofs, mesh.ballast_dofs])
    model = TrackModel(p)
    for _ in range(5000):
        model.step(1.0e-4, positions, forces)
    scale = np.abs(u_static[translations]).max()
    assert np.abs(model.state[0, translations] - u_static[translations]).max() < 2e-5 * scale
    for _ in range(20):
        static.step(1.0e-4, positions, forces)
    assert np.abs(static.state[0] - u_static).max() < 1e-10 * scale
    assert np.abs(static.state[1]).max() < 1e-10 * scale / 1e-4
