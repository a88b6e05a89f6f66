"""simulation.approach_step: the macro-step schedule, its checks, and the peaks on its grid."""
import numpy as np
import pytest

from railjoint import scenario
from railjoint.scenario import schedule
from railjoint.errors import ScenarioError
from railjoint.results.peaks import contact_loss, wheel_peaks
from railjoint_contact.geometry import read_profile


def _scenario(*overrides):
    return scenario.load(None, list(overrides))


def test_off_by_default_one_phase_of_every_step():
    s = _scenario()
    assert s["simulation"]["approach_step"] == 0.0
    assert list(s.phases) == [(0, 35000, 1)]
    assert s.steps == 35000


def test_phases_switch_10_ms_before_the_dip_on_the_fine_grid():
    s = _scenario("simulation.approach_step=1e-4")
    (first, switch, k), (start, last, stride) = s.phases
    h, v = s["simulation"]["step"], s["vehicle"]
    assert (first, k, start, last, stride) == (0, 5, switch, 35000, 1) and switch % 5 == 0
    dip = s["joint"]["position"] - 0.5 * s["joint"]["length"]
    reach = (dip - v["start_position"]) / v["speed"]  # the leading wheel at the dip's start [s]
    # the switch is the last approach boundary at least FINE_LEAD before the dip
    assert reach - schedule.FINE_LEAD - 5 * h < switch * h <= reach - schedule.FINE_LEAD
    assert s.steps == switch // 5 + 35000 - switch


def test_first_feature_of_a_measured_profile_a_step_and_a_hanging_sleeper():
    s = scenario.load(scenario.shipped("measured_joint"))
    positions = read_profile(s["joint"]["profile"])[0]
    assert s["contact"]["wheel_filter"]  # the shipped scenario filters: a wheel radius earlier
    assert schedule.first_feature(s, s.profile) == pytest.approx(s["joint"]["position"] + positions[0]
                                                      - s["contact"]["wheel_radius"])
    hanging = _scenario("track.sleeper=[{index = 40, gap = 0.001}]")
    assert schedule.first_feature(hanging, hanging.profile) == pytest.approx(39 * 0.6)


@pytest.mark.parametrize("value, words", [
    (3e-5, "whole multiple >= 2"), (2e-5, "whole multiple >= 2"), (1.1e-4, "whole multiple")])
def test_an_approach_step_not_a_multiple_is_refused(value, words):
    with pytest.raises(ScenarioError, match=words) as error:
        _scenario(f"simulation.approach_step={value}")
    assert "simulation.approach_step" in str(error.value)


def test_refused_beyond_the_sleeper_passing_limit():
    """H <= s / (20 V): 0.6 m / (20 x 27.78 m/s) = 1.08 ms at 100 km/h; 1e-3 s runs."""
    assert schedule.ratio(_scenario("simulation.approach_step=1e-3")) == 50
    with pytest.raises(ScenarioError, match=r"sleeper passing .* <= 0\.00108 s"):
        _scenario("simulation.approach_step=1.2e-3")
    assert _scenario("simulation.approach_step=1.2e-3", "simulation.check_step=false")


def test_the_switch_is_never_after_the_joint_centre_and_leads_the_wheel_filter():
    s = _scenario("joint.depth=0", "joint.step_height=0.001", "contact.wheel_filter=true")
    assert schedule.first_feature(s, s.profile) == pytest.approx(27.3 - s["contact"]["wheel_radius"])
    late = _scenario("contact.wheel_filter=false")
    assert schedule.first_feature(late, late.profile) == pytest.approx(27.3 - 0.25)


def test_peaks_are_not_read_from_coarse_samples():
    """A switch too late for the windows (not reachable through a scenario): no P1 or P2 from
    coarse samples, a note instead."""
    h, t_c = 2e-5, 0.05
    time = np.concatenate([np.arange(0, 600) * 1e-4, 0.06 + np.arange(0, 3000) * h])
    force = 1e5 + 1e4 * np.sin(2 * np.pi * 40 * time)
    peaks = wheel_peaks(time, force, 25.0 * time, 25.0 * t_c, 1e5)
    assert peaks["P1"] is None and "fine step" in peaks["P1_note"]
    assert peaks["P2"] is None and "fine step" in peaks["P2_note"]


def test_refused_with_a_random_irregularity_and_beyond_the_lagged_limits():
    with pytest.raises(ScenarioError, match="random track irregularity"):
        _scenario("simulation.approach_step=1e-4", 'irregularity.spectrum="fra"')
    with pytest.raises(ScenarioError, match="approach_step .* stability limit"):
        _scenario("simulation.approach_step=1e-4", 'simulation.coupling="explicit"')


def test_peaks_on_an_approach_grid_equal_those_on_the_uniform_grid():
    """P1/P2 read only the fine part: a signal sampled coarse before the switch and fine after
    gives the same peaks as the same signal sampled fine throughout."""
    h, t_c, speed = 2e-5, 0.05, 25.0
    fine = np.arange(4501) * h
    t = fine - t_c
    force = 1e5 + 1.5e5 * np.exp(-0.5 * ((t - 3e-4) / 5e-4) ** 2) * np.cos(2e3 * np.pi * (t - 3e-4)) \
        + 6e4 * np.exp(-0.5 * ((t - 4e-3) / 2e-3) ** 2)
    keep = np.concatenate([np.arange(0, 1000, 5), np.arange(1000, len(fine))])  # switch at 20 ms
    uniform = wheel_peaks(fine, force, speed * fine, speed * t_c, 1e5)
    mixed = wheel_peaks(fine[keep], force[keep], speed * fine[keep], speed * t_c, 1e5)
    for key in ("P1", "t_P1", "P2", "t_P2", "max_force", "t_joint"):
        assert mixed[key] == pytest.approx(uniform[key], rel=1e-12, abs=1e-15), key


def test_time_in_air_counts_each_sample_for_its_own_step():
    time = np.concatenate([np.arange(0, 100) * 1e-4, 1e-2 + np.arange(0, 500) * 2e-5])
    force = np.ones_like(time)
    force[10:20] = 0.0      # 10 coarse samples: 1 ms
    force[300:350] = 0.0    # 50 fine samples: 1 ms
    assert contact_loss(time, force) == {"first_time": pytest.approx(1e-3),
                                         "time_in_air": pytest.approx(2e-3, rel=1e-9)}


def test_export_ssp_refuses_an_approach_step(tmp_path):
    from railjoint.tools import ssp
    with pytest.raises(ScenarioError, match="approach_step must be 0 for export-ssp"):
        ssp.export_ssp(_scenario("simulation.approach_step=1e-4"), {}, tmp_path / "x.ssp")
    assert not list(tmp_path.iterdir())
