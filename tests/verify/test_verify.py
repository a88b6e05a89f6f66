"""railjoint verify: observed convergence orders and the quick report."""
import math

import pytest

from railjoint import cli
from railjoint.verify import suite as verify


def test_observed_orders_of_exact_power_laws():
    steps = [1e-4, 5e-5, 2e-5, 1e-5]
    for order in (1.0, 2.0):
        o = verify.observed_orders(steps, [h**order for h in steps])
        assert o["fit_finest_3"] == pytest.approx(order, rel=1e-12)
        assert all(p == pytest.approx(order, rel=1e-12) for p in o["pairwise"])


@pytest.fixture(scope="module")
def quick(fmus):
    return verify.collect(fmus, quick=True)


def test_iterative_coupling_meets_the_monolithic_bounds(quick):
    row = quick["coupling"]["iterative"]
    assert abs(row["P1_1_error"]) <= verify.PEAK_TOLERANCE
    assert abs(row["P2_1_error"]) <= verify.PEAK_TOLERANCE
    assert row["rms_over_p0"] <= verify.RMS_TOLERANCE
    # the explicit scheme is measurably worse (7 % on P1 at the default step)
    assert quick["coupling"]["explicit"]["rms_over_p0"] > 10 * row["rms_over_p0"]


def test_convergence_orders_are_about_two_and_one(quick):
    orders = quick["convergence"]["orders"]
    # Newmark + converged coupling is second order (measured 2.0 on 5e-5..1e-5 s); the
    # explicit scheme lags the forces by one step, first order (measured 1.3 there, tending to
    # 1.06 at finer steps: the bounds leave room for the coarse end of the range)
    assert 1.7 <= orders["iterative"]["fit_finest_3"] <= 2.5
    assert 0.8 <= orders["explicit"]["fit_finest_3"] <= 1.6


def test_quick_report_is_written_and_passes(quick, tmp_path):
    report = verify.write_report(quick, tmp_path / "verify")
    text = report.read_text()
    for heading in ("Coupling error", "Step-size convergence", "Mesh convergence", "Physics checks",
                    "P2 against the cut-off"):
        assert heading in text
    assert (tmp_path / "verify" / "step_convergence.png").stat().st_size > 0
    assert (tmp_path / "verify" / "mesh_convergence.png").stat().st_size > 0
    assert verify.passes(quick), [c for c in quick["physics"] if not c["ok"]]
    assert "**FAIL**" not in text
    assert not math.isnan(quick["mesh"][0]["max_force"])


def test_verify_command_exits_1_when_a_check_fails(tmp_path, fmus, monkeypatch, capsys):
    fmu_dir = next(iter(fmus.values())).parent
    monkeypatch.setattr(verify, "collect", lambda fmus, quick, built_in_track: {"quick": quick})
    monkeypatch.setattr(verify, "write_report", lambda findings, out: tmp_path / "report.md")
    monkeypatch.setattr(verify, "passes", lambda findings: False)
    assert cli.main(["verify", "--quick", "--out", str(tmp_path / "v"), "--fmu-dir", str(fmu_dir)]) == 1
    assert "SOME CHECKS FAIL" in capsys.readouterr().out


def test_a_user_track_skips_the_sections_against_the_built_in_physics(quick, tmp_path, fmus, lumped):
    """Sections 1 and 2 compare the co-simulation with the monolithic solver, which runs the
    built-in track: for a user's track FMU they say so and are skipped, not failed."""
    from railjoint.tools import build
    assert build.has_built_in_track(fmus["track"]) and build.has_built_in_track(fmus["track_ballast"])
    assert not build.has_built_in_track(lumped) and not build.has_built_in_track(fmus["vehicle"])
    findings = {**quick, "coupling": None, "convergence": None}
    text = verify.write_report(findings, tmp_path / "v").read_text()
    assert text.count(verify.NOT_BUILT_IN) == 2 and "**FAIL**" not in text
    assert not (tmp_path / "v" / "step_convergence.png").exists()
    assert verify.passes(findings)


def test_peak_sensitivity_rows(quick):
    """P2 at 100-300 Hz stays within the widened window's raw maximum and grows with the cut-off
    (a narrower kernel averages less of the crest; measured 225.3, 232.6, 234.3, 235.6 kN);
    P1 stays the first impact peak at every pad damping."""
    from railjoint.verify import peak_checks
    cut = quick["peaks"]["cutoff"]
    assert [r["cutoff"] for r in cut] == [100.0, 150.0, 200.0, 300.0]
    p2 = [r["P2"] for r in cut]
    assert all(a < b for a, b in zip(p2, p2[1:])) and p2[-1] < cut[0]["P1"]
    assert all(c["ok"] for c in peak_checks.check_rows(quick["peaks"]))
    pad = quick["peaks"]["pad_damping"]
    assert [r["factor"] for r in pad] == [0.5, 1.0, 2.0]
    assert pad[1]["eta_100Hz"] == pytest.approx(0.262, abs=1e-3)
    assert pad[1]["eta_1kHz"] == pytest.approx(2.62, abs=1e-2)
