"""Shared fixtures: the FMUs are built once per test session into a temporary cache."""
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

from railjoint.tools import build


@pytest.fixture(scope="session", autouse=True)
def private_temp_folder(tmp_path_factory):
    """The system temp folder of the session (and of the tools it starts: ecos unpacks an SSP
    into ``$TMPDIR/ecos_ssp_<uuid>``, Dask keeps ``dask-scratch-space`` there) is a folder of
    pytest's own temporary tree, so no test leaves files in /tmp."""
    folder = tmp_path_factory.mktemp("system-temp")
    saved_env, saved_tempdir = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"], tempfile.tempdir = str(folder), str(folder)
    yield folder
    tempfile.tempdir = saved_tempdir
    if saved_env is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = saved_env


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """``{kind: path}`` of freshly built vehicle, track and contact FMUs."""
    return build.ensure_fmus(tmp_path_factory.mktemp("fmu-cache"))


@pytest.fixture
def share_kernels():
    """``share_kernels(cache)``: links the session's compiled kernels (numba's cache of the
    content-keyed copies, :mod:`railjoint_track.jit_cache`) into ``cache``, a test's future
    ``RAILJOINT_CACHE`` (call it before setting that), so that the test's processes load them
    instead of compiling again (only the slow test of tests/physics/test_kernels.py does)."""
    def link(cache):
        from railjoint.solvers.monolithic import compiled_loop
        from railjoint_track import kernels
        Path(cache).mkdir(parents=True, exist_ok=True)
        for module in (kernels, compiled_loop()):
            folder = Path(module.__file__).parent
            (Path(cache) / folder.name).symlink_to(folder, target_is_directory=True)
    return link


def _rewrite_fmu(source, target, member: str, edit):
    """Copy the FMU ``source`` to ``target`` with archive member ``member`` replaced by
    ``edit(its bytes)``; returns ``target``."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, edit(data) if item.filename == member else data)
    return target


@pytest.fixture
def rewrite_fmu():
    """``rewrite_fmu(source, target, member, edit)``: an FMU copy with one member edited."""
    return _rewrite_fmu


EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "lumped_track_fmu.py"


def build_user_fmu(script: Path, out: Path) -> Path:
    """Build as docs/interface.md says: ``pythonfmu build -f script --handle-state``."""
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "--handle-state",
                    "-d", str(out)], check=True, capture_output=True, text=True)
    return next(out.glob("*.fmu"))


@pytest.fixture(scope="session")
def lumped(tmp_path_factory):
    """The documented user track FMU example (docs/examples/lumped_track_fmu.py), built."""
    return build_user_fmu(EXAMPLE, tmp_path_factory.mktemp("lumped"))


#: Test modules that drive tools outside Python's FMI stack (libcosim, ecos, gcc, fmutool, Dask).
EXTERNAL = {"test_hosts.py", "test_ssp.py", "test_ssp_geometry.py"}
#: Test modules and fixtures of about 5 s or more (the limit sweeps, the verify report).
SLOW_MODULES = {"test_limits.py", "test_checks.py"}
SLOW_FIXTURES = {"quick", "depth_sweep", "speed_sweep"}


def pytest_collection_modifyitems(config, items):
    """Markers by what a test uses: ``needs_fmus`` for every test that takes the built FMUs
    (the ``fmus`` or ``lumped`` fixtures), ``external`` for the modules of :data:`EXTERNAL` and the
    Dask tests, ``slow`` for :data:`SLOW_MODULES` and :data:`SLOW_FIXTURES`.  ``pytest -m "not
    external"`` runs without those tools (they also skip when missing), ``-m "not slow"`` in about
    a minute."""
    for item in items:
        names = set(getattr(item, "fixturenames", ()))
        module = Path(str(item.fspath)).name
        if module in SLOW_MODULES or names & SLOW_FIXTURES or "dask" in item.name:
            item.add_marker(pytest.mark.slow)
        if names & {"fmus", "lumped"}:
            item.add_marker(pytest.mark.needs_fmus)
        if module in EXTERNAL or "dask" in item.name:
            item.add_marker(pytest.mark.external)
