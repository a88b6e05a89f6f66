"""The FMUs outside Python: a C host (tests/c_host/host.c) run with railjoint.tools.hosts' environment,
and fmutool's compliance check."""
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import fmpy
import pytest

from railjoint.tools import build, hosts
from railjoint_contact import hertz
from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters

HOST_SOURCE = Path(__file__).resolve().parents[1] / "c_host" / "host.c"
#: The host's environment is this plus railjoint.tools.hosts' variables, nothing from the test process:
#: what `railjoint fmu-env` prints must be enough.
MINIMAL_ENV = {"PATH": "/usr/bin:/bin"}
P0 = 110362.5  # static wheel load of the default vehicle [N]


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """The C host, compiled against the FMI 2.0 headers fmpy ships."""
    gcc = shutil.which("gcc") or ("/usr/bin/gcc" if Path("/usr/bin/gcc").exists() else None)
    if gcc is None:
        pytest.skip("gcc not found: cannot build the C host")
    headers = Path(fmpy.__file__).parent / "c-code"
    if not (headers / "fmi2FunctionTypes.h").exists():
        pytest.skip(f"no FMI 2.0 headers in {headers}")
    binary = tmp_path_factory.mktemp("c_host") / "host"
    subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", "-I", str(headers),
                    str(HOST_SOURCE), "-o", str(binary), "-ldl"], check=True)
    return binary


@pytest.fixture(scope="module")
def env_script(tmp_path_factory):
    """The printed environment (what `railjoint fmu-env` shows), as a file for sh to source."""
    path = tmp_path_factory.mktemp("fmu_env") / "env.sh"
    path.write_text(hosts.format_environment(hosts.fmu_environment()))
    return path


class Extracted:
    """An unzipped FMU with what a host needs from its modelDescription.xml."""

    def __init__(self, fmu: Path, folder: Path):
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(folder)
        root = ElementTree.parse(folder / "modelDescription.xml").getroot()
        self.folder = folder.resolve()
        self.model_id = root.find("CoSimulation").get("modelIdentifier")
        self.guid = root.get("guid")
        self.vr = {v.get("name"): int(v.get("valueReference")) for v in root.iter("ScalarVariable")}


@pytest.fixture(scope="module")
def extracted(fmus, tmp_path_factory):
    folder = tmp_path_factory.mktemp("extracted")
    return {kind: Extracted(fmus[kind], folder / kind) for kind in ("contact", "track")}


def run_host(host, fmu: Extracted, outputs, init=(), after_init=(), step=2e-5, steps=0,
             env_script=None, env=None):
    """Run the host; ``init``/``after_init`` are ``(name, value)`` pairs set in/after initialization.

    With ``env_script`` the host starts from ``MINIMAL_ENV`` with the script sourced by sh.
    """
    args = [str(host), str(fmu.folder), fmu.model_id, fmu.guid, repr(step), str(steps),
            ",".join(str(fmu.vr[name]) for name in outputs)]
    args += [f"{fmu.vr[name]}={value!r}" for name, value in init]
    args += [f"+{fmu.vr[name]}={value!r}" for name, value in after_init]
    if env_script is not None:
        args = ["sh", "-c", '. "$1" || exit 97; shift; exec "$@"', "sh", str(env_script)] + args
    return subprocess.run(args, env=env if env is not None else MINIMAL_ENV,
                          capture_output=True, text=True, timeout=60)


def parse(stdout: str, fmu: Extracted, outputs) -> list[dict[str, float]]:
    """``[{"t": t, name: value, ...}]``, one per printed line (after init, after each step)."""
    rows = []
    for line in stdout.splitlines():
        fields = dict(item.split("=") for item in line.split())
        rows.append({"t": float(fields["t"]),
                     **{name: float(fields[str(fmu.vr[name])]) for name in outputs}})
    return rows


def succeeded(result) -> None:
    assert result.returncode == 0, f"host exit {result.returncode}\n{result.stdout}\n{result.stderr}"


# --- the environment -------------------------------------------------------------------------

def test_environment_points_at_this_interpreter():
    env = hosts.fmu_environment()
    assert set(env) == {"LD_PRELOAD", "PYTHONHOME", "PYTHONPATH"}
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    libpython = Path(env["LD_PRELOAD"])
    assert libpython.is_file() and libpython.name.startswith(f"libpython{version}")
    assert (Path(env["PYTHONHOME"].split(":")[0]) / "lib" / f"python{version}" / "os.py").is_file()
    path = env["PYTHONPATH"].split(":")
    for module in hosts.REQUIRED_MODULES:
        assert any((Path(folder) / module / "__init__.py").is_file() for folder in path), module


def test_format_environment_survives_the_shell(tmp_path):
    """Quoting: sh reads back exactly the values, spaces, quotes and ``$`` included."""
    env = {"PYTHONPATH": "/a b/it's:$HOME/x", "PYTHONHOME": "/plain", "LD_PRELOAD": '/q"uote'}
    text = hosts.format_environment(env)
    lines = text.splitlines()
    assert len(lines) == 6 and all(line.startswith("# ") for line in lines[::2])
    assert [line.split("=")[0] for line in lines[1::2]] == [f"export {name}" for name in env]
    script = tmp_path / "env.sh"
    script.write_text(text)
    shown = subprocess.run(["sh", "-c", '. "$1"; printf "%s\\n" "$PYTHONPATH" "$PYTHONHOME" '
                            '"$LD_PRELOAD"', "sh", str(script)], env=MINIMAL_ENV,
                           capture_output=True, text=True, check=True).stdout
    assert shown.splitlines() == list(env.values())


def test_environment_errors_are_plain(monkeypatch):
    monkeypatch.setattr(sys, "platform", "win32")
    with pytest.raises(hosts.HostEnvironmentError, match="only supported on Linux, not 'win32'"):
        hosts.fmu_environment()
    monkeypatch.undo()
    static = {"LDLIBRARY": "libpython3.11.a", "INSTSONAME": "libpython3.11.a"}
    real = hosts.sysconfig.get_config_var
    monkeypatch.setattr(hosts.sysconfig, "get_config_var", lambda key: static.get(key, real(key)))
    with pytest.raises(hosts.HostEnvironmentError, match="no shared libpython"):
        hosts.fmu_environment()


# --- the C host ------------------------------------------------------------------------------

def test_host_without_the_environment_cannot_load_the_fmu(host, extracted):
    """pythonfmu's binary leaves the Py* symbols to the host: dlopen (RTLD_NOW) refuses it.

    Deterministic: the dynamic linker checks every symbol at load time, before any FMI call.
    """
    result = run_host(host, extracted["contact"], ["F1"])
    assert result.returncode == 1, result.stderr
    assert re.search(r"dlopen failed: .*undefined symbol: _?Py", result.stderr), result.stderr
    assert result.stdout == ""


def test_contact_fmu_in_a_c_host(host, extracted, env_script):
    """Parameters and inputs by value reference; F1 as the physics module computes it.

    Exact equality: the FMU runs the same plain-float Python code on the same interpreter build,
    and %.17g round-trips a double.  The inputs put wheel 1 in the dip (irr1 > 0) with
    non-default parameters, so a lost parameter, input or value reference changes F1.
    """
    contact = extracted["contact"]
    G, depth, length, position = 5.0e-8, 0.003, 0.6, 27.3
    x1, zw1, zr1 = 27.2, 2.4e-3, 6.0e-4
    init = [("hertz_constant", G), ("joint.depth", depth), ("joint.length", length),
            ("joint.position", position), ("x1", x1), ("x2", x1 - 1.8), ("zw1", zw1),
            ("zr1", zr1)]
    outputs = ["F1", "delta1", "irr1"]
    result = run_host(host, contact, outputs, init=init, steps=2, env_script=env_script)
    succeeded(result)
    rows = parse(result.stdout, contact, outputs)
    F, delta, irr = hertz.contact_force(zw1, zr1, x1, G, depth, length, position)
    assert irr > 0.0 and F > 0.0
    assert [row["t"] for row in rows] == pytest.approx([0.0, 2e-5, 4e-5], rel=1e-12)
    for row in rows:  # after initialization and after each step
        assert (row["F1"], row["delta1"], row["irr1"]) == (F, delta, irr)


def test_track_fmu_in_a_c_host(host, extracted, env_script):
    """Static deflection at exit of initialization, then steps under a changed force.

    Tolerance 1e-12: the FMU runs the same TrackModel source on the same numpy/scipy (the
    PYTHONPATH of the environment), so host and test agree to round-off (they agree to the
    last bit here; 1e-12 leaves room for a BLAS that orders sums by thread count).  A wrong
    force, position, parameter or step size moves zr1 by far more: 1 N more force is 9e-6.
    """
    track = extracted["track"]
    x1, x2, pad_stiffness, F1_step, h, steps = 11.7, 9.9, 1.5e8, 1.3 * P0, 2e-5, 4
    init = [("pad_stiffness", pad_stiffness), ("x1", x1), ("x2", x2), ("F1", P0), ("F2", P0)]
    # the contract's initial-load parameters, where the FMU has them (docs/interface.md)
    init += [(name, P0) for name in ("initial_F1", "initial_F2") if name in track.vr]
    outputs = ["zr1", "zr2"]
    result = run_host(host, track, outputs, init=init, after_init=[("F1", F1_step)], step=h,
                      steps=steps, env_script=env_script)
    succeeded(result)
    rows = parse(result.stdout, track, outputs)
    assert len(rows) == steps + 1

    model = TrackModel(TrackParameters(pad_stiffness=pad_stiffness))
    model.set_static((x1, x2), (P0, P0))
    expected = [(model.rail_displacement(x1, P0), model.rail_displacement(x2, P0))]
    for _ in range(steps):
        u = model.step(h, (x1, x2), (F1_step, P0))[0]
        expected.append((u[0], u[1]))

    assert 7.0e-4 < expected[0][0] < 8.0e-4  # a static deflection of the right size
    assert expected[-1][0] - expected[0][0] > 1e-6  # the force step moved the rail
    for row, (zr1, zr2) in zip(rows, expected):
        assert row["zr1"] == pytest.approx(zr1, rel=1e-12, abs=0)
        assert row["zr2"] == pytest.approx(zr2, rel=1e-12, abs=0)


def test_an_fmu_error_reaches_the_c_host(host, extracted, env_script):
    """A Python exception in the slave: fmi2Fatal, its text through the logger, exit 1."""
    track = extracted["track"]
    result = run_host(host, track, ["zr1"], init=[("x1", 100.0)], env_script=env_script)
    assert result.returncode == 1, result.stderr
    assert "x1 = 100.0 m is off the track" in result.stderr
    assert "host: fmi2ExitInitializationMode: status 4" in result.stderr  # 4: fmi2Fatal
    assert result.stdout == ""


# --- fmutool ---------------------------------------------------------------------------------

def _fmutool():
    beside = Path(sys.executable).with_name("fmutool")
    return str(beside) if beside.exists() else shutil.which("fmutool")


COMPLIANT = "This FMU seems to be compliant with FMI-2.0."


def fmutool_check(fmu: Path):
    tool = _fmutool()
    if tool is None:
        pytest.skip("fmutool (fmu-manipulation-toolbox) is not installed")
    return subprocess.run([tool, "-input", str(fmu), "-check"], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("kind", list(build.FMUS))
def test_fmutool_reports_each_fmu_compliant(fmus, kind):
    result = fmutool_check(fmus[kind])
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert COMPLIANT in output and "ERROR" not in output, output


def test_fmutool_rejects_a_broken_model_description(fmus, tmp_path, rewrite_fmu):
    """The check above can fail: an invalid ``initial`` on the outputs is caught."""
    broken = rewrite_fmu(fmus["contact"], tmp_path / "Broken.fmu", "modelDescription.xml",
                         lambda data: data.replace(b'initial="calculated"', b'initial="bogus"'))
    result = fmutool_check(broken)
    output = result.stdout + result.stderr
    assert result.returncode != 0 and COMPLIANT not in output, output
