"""The measured profile, random irregularity and wheel filter travel inside an SSP package
(String, Boolean and Integer parameters in the contact FMU's SSV) and libcosim and ecos run it as
the master's Jacobi coupling does."""
import numpy as np
import pytest

from railjoint import scenario
from railjoint_contact.geometry import example_profile_path, parse_profile_text, read_profile

# ---------------------------------------------------------------------------------------------
# SSP: the measured profile travels inside the package (String and Boolean parameters in the SSV)
# ---------------------------------------------------------------------------------------------

MEASURED = ['joint.shape="measured"', f'joint.profile="{example_profile_path()}"',
            "contact.wheel_filter=true", 'irregularity.spectrum="fra"', "irregularity.seed=3"]


@pytest.fixture(scope="module")
def measured_package(fmus, tmp_path_factory):
    from railjoint.tools import ssp
    from test_ssp import SHORT as SSP_SHORT, STEP
    s = scenario.load(None, SSP_SHORT + [f"simulation.step={STEP}"] + MEASURED)
    return s, ssp.export_ssp(s, fmus, tmp_path_factory.mktemp("ssp") / "measured.ssp")


def test_measured_profile_travels_in_the_ssv(measured_package):
    from railjoint.tools import ssp
    from test_ssp import _ssv
    s, package = measured_package
    ssp.validate_package(package)
    contact = _ssv(package, "contact")
    assert contact["joint.shape"] == ("String", "measured")
    assert contact["wheel_filter"] == ("Boolean", "true")
    assert contact["irregularity.seed"] == ("Integer", "3")
    kind, text = contact["joint.profile"]
    points = parse_profile_text(text)
    expected = read_profile(example_profile_path())
    assert kind == "String" and np.array_equal(points[0], expected[0]) \
        and np.array_equal(points[1], expected[1])


@pytest.mark.parametrize("tool", ["libcosim", "ecos"])
def test_tools_run_the_measured_profile_package_as_the_master(tool, fmus, measured_package):
    """libcosim and ecos read the String/Boolean/Integer parameters from the SSV: their forces
    equal the master's Jacobi coupling on the same scenario (as tests/tools/test_ssp.py for the dip)."""
    from railjoint.solvers.cosim import master as cosim
    from test_ssp import STEP, TOOLS, _steps
    s, package = measured_package
    forces = TOOLS[tool](package, STEP, _steps(s))
    jacobi = scenario.load_any(s, {"simulation": {"coupling": "jacobi"}})
    result = cosim.run(jacobi, fmus, progress=False)
    reference = np.c_[result.columns["F1"], result.columns["F2"]]
    p0 = result.static_wheel_load
    assert np.max(np.abs(forces - reference)) / p0 < 1e-9
    assert forces[:, 0].max() > 1.2 * p0  # the run crosses the joint
