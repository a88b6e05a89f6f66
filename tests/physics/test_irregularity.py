"""Random track irregularity (railjoint_contact.irregularity): its PSD estimated by Welch from the
contact FMU's ``irr1`` output along the track, determinism across processes, and a run."""
import hashlib
import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import welch

from railjoint import scenario
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import contract
from railjoint.solvers.cosim.slave import Slave
from railjoint_contact.geometry import RailProfile

LONGEST = 27.0          # [m] max_wavelength: the 54 m track holds two of the longest waves
SHORTEST = LONGEST / 32  # [m] min_wavelength: five octaves


def target(name: str, omega, grade: int = 4):
    """The spectra as their sources write them (independent of the package's code), S in
    m^2/(rad/m), Omega in rad/m.  FRA (Hamid & Yang 1981; Berawi 2013): k A_v Omega_c^2 /
    (Omega^2 (Omega^2 + Omega_c^2)), k = 0.25, Omega_c = 0.8245 rad/m, A_v in cm^2 rad/m.
    German (Zhai 2020; Guo et al. 2012): A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2)),
    Omega_c = 0.8246, Omega_r = 0.0206 rad/m, A_v = 4.032e-7 (low) / 1.080e-6 (high) m^2 rad/m."""
    if name == "fra":
        av = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}[grade] * 1e-4
        return 0.25 * av * 0.8245**2 / (omega**2 * (omega**2 + 0.8245**2))
    av = {"german-low": 4.032e-7, "german-high": 1.080e-6}[name]
    return av * 0.8246**2 / ((omega**2 + 0.0206**2) * (omega**2 + 0.8246**2))


def _fmu_irregularity(fmus, values: dict, positions) -> np.ndarray:
    """The contact FMU's ``irr1`` with the leading wheel at each of ``positions`` [m]."""
    slave = Slave(fmus["contact"], "contact", contract.REQUIRED["contact"])
    try:
        slave.set_parameters(values)
        slave.setup(0.0, 1.0)
        slave.exit_initialization()
        x1, irr1 = slave.batch(("x1",)), slave.batch(("irr1",))
        out = np.empty(len(positions))
        for i, x in enumerate(positions):
            x1.set((x,))
            out[i] = irr1.get()[0]
        return out
    finally:
        slave.close()


def _octave_errors(omega, psd, name, grade, low_edge, octaves):
    """Relative error of the mean PSD over each octave ``[w, 2w)`` from ``low_edge`` [rad/m]
    (the last one closed), against the mean of the target over the same bins."""
    errors = []
    for i in range(octaves):
        lo, hi = low_edge * 2**i, low_edge * 2 ** (i + 1)
        inside = (omega >= lo * (1 - 1e-9)) & ((omega < hi) if i < octaves - 1 else (omega <= hi * (1 + 1e-9)))
        errors.append(psd[inside].mean() / target(name, omega[inside], grade).mean() - 1.0)
    return np.array(errors)


def _values(overrides, track_length=None):
    values = contract.parameters("contact", scenario.load(None, [
        "joint.depth=0.0", f"irregularity.min_wavelength={SHORTEST}",
        f"irregularity.max_wavelength={LONGEST}", *overrides]))
    if track_length is not None:
        values["track_length"] = track_length
    return values


@pytest.mark.parametrize("name, grade", [("fra", 4), ("fra", 1), ("german-low", 4),
                                         ("german-high", 4)])
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_psd_of_the_fmus_output_along_the_track_matches_the_spectrum(fmus, name, grade, seed):
    """Welch over the whole 54 m track, one rectangular-window segment (the profile is periodic
    over the track and its frequencies are the track's harmonics, which this estimator's bins
    hit exactly; shorter or tapered segments mix neighbouring harmonics).  Sampled every 10 mm,
    between the FMU's 0.2 mm grid nodes, so its linear interpolation is in the estimate
    (attenuation of the shortest, 0.84 m wave: about (pi dx/lambda)^2/6 = 1e-7)."""
    values = _values([f'irregularity.spectrum="{name}"', f"irregularity.grade={grade}",
                      f"irregularity.seed={seed}"])
    dx = 0.01
    positions = np.arange(0.0, 54.0, dx) + 7.3e-5  # off the grid nodes
    irr = _fmu_irregularity(fmus, values, positions)
    omega, psd = welch(irr, fs=2 * np.pi / dx, window="boxcar", nperseg=irr.size, detrend=False)
    errors = _octave_errors(omega, psd, name, grade, 2 * np.pi / LONGEST, 5)
    print(name, grade, seed, "octave errors %", np.round(100 * errors, 5))
    assert np.all(np.abs(errors) < 0.10), errors


def test_psd_by_averaged_welch_segments_on_a_long_track(fmus):
    """A genuine averaged Welch estimate (Hann, 108 m segments = 4 longest waves, 50 % overlap,
    7 segments) on a 432 m track: within 10 % over the octaves of the band, except the lowest,
    where the band's sharp edge leaks through the window's main lobe (measured -9 to -25 %)."""
    dx = 0.02
    for seed in (0, 1, 2):
        values = _values(['irregularity.spectrum="fra"', f"irregularity.seed={seed}"], 432.0)
        irr = _fmu_irregularity(fmus, values, np.arange(0.0, 432.0, dx))
        omega, psd = welch(irr, fs=2 * np.pi / dx, window="hann", nperseg=int(108 / dx),
                           detrend=False)
        errors = _octave_errors(omega, psd, "fra", 4, 2 * np.pi / LONGEST, 5)
        print("hann seed", seed, "octave errors %", np.round(100 * errors, 2))
        assert np.all(np.abs(errors[1:]) < 0.10), errors


def test_variance_is_the_integral_of_the_spectrum_over_the_band():
    profile = RailProfile(depth=0.0, spectrum="german-high", seed=3, min_wavelength=SHORTEST,
                          max_wavelength=LONGEST)
    irr = profile.evaluate(np.arange(0.0, 54.0, 0.005))
    k = np.arange(2, 65)  # harmonics of 54 m with 27/32 m <= wavelength <= 27 m
    omega = 2 * np.pi * k / 54.0
    assert irr.var() == pytest.approx(np.sum(target("german-high", omega)) * 2 * np.pi / 54.0,
                                      rel=1e-3)
    assert abs(irr.mean()) < 1e-3 * irr.std()


CODE = ("import hashlib, numpy as np\n"
        "from railjoint_contact.geometry import RailProfile\n"
        "p = RailProfile(spectrum='fra', grade=2, seed=11, wheel_filter=True)\n"
        "print(hashlib.sha256(p.evaluate(np.linspace(0, 54, 5001)).tobytes()).hexdigest())\n")


def test_same_seed_same_profile_in_another_process():
    here = RailProfile(spectrum="fra", grade=2, seed=11, wheel_filter=True)
    digest = hashlib.sha256(here.evaluate(np.linspace(0, 54, 5001)).tobytes()).hexdigest()
    other = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True)
    assert other.stdout.strip() == digest
    again = RailProfile(spectrum="fra", grade=2, seed=12, wheel_filter=True)
    assert not np.array_equal(again.evaluate([10.0, 20.0]), here.evaluate([10.0, 20.0]))


def test_profile_does_not_depend_on_the_joint_position():
    # the random part is defined in track coordinates; the grid is anchored at the joint centre
    a = RailProfile(depth=0.0, spectrum="fra", seed=5, position=27.3)
    b = RailProfile(depth=0.0, spectrum="fra", seed=5, position=13.1)
    x = np.linspace(1.0, 53.0, 777)
    assert np.allclose(a.evaluate(x), b.evaluate(x), rtol=0, atol=1e-6 * np.abs(a.evaluate(x)).max())


@pytest.mark.parametrize("override, match", [
    ("irregularity.max_wavelength=60.0", "max_wavelength must be <= the track length"),
    ("irregularity.min_wavelength=30.0", "min_wavelength < max_wavelength"),
    ("irregularity.grade=7", "irregularity.grade must be one of"),
    ('irregularity.spectrum="pink"', "irregularity.spectrum must be one of"),
    ("irregularity.min_wavelength=0.001", "min_wavelength must be >="),
])
def test_bad_irregularity_keys_are_refused(override, match):
    with pytest.raises(scenario.ScenarioError, match=match):
        scenario.load(None, ['irregularity.spectrum="fra"', override])


def test_monolithic_and_cosim_see_the_same_random_profile(fmus):
    from railjoint.solvers.cosim import master as cosim
    s = scenario.load(None, ["vehicle.start_position=25.5", "simulation.duration=0.02",
                             'irregularity.spectrum="fra"', "irregularity.seed=4",
                             "contact.wheel_filter=true"])
    mono = monolithic.run(s).columns
    co = cosim.run(s, fmus, progress=False).columns
    p0 = mono["F1"][0]
    assert np.max(np.abs(mono["F1"] - co["F1"])) < 1e-3 * p0
    assert mono["zw1"][0] == co["zw1"][0]  # the same static start: the same irr at t = 0
