"""Issue 12, "a crash at process exit": pythonfmu 0.7.0's interpreter state and script dicts.

pythonfmu 0.7.0 keeps a global ``std::shared_ptr<PyState> pyState`` per library (the local
symbol ``(anonymous namespace)::pyState``).  A library still loaded at ``exit()`` tore it down
twice and corrupted the heap; ``Slave.close`` now resets it through the exported
``finalizePythonInterpreter()`` (``railjoint.solvers.cosim.slave.release_interpreter_state``).  The observable:
the 16 bytes of that pointer (object, control block), read from every pythonfmu library still
mapped in the process, located by the library's ``.symtab``.

pythonfmu's ``findClass`` also releases one reference to the slave script's module dict per
instantiation that it does not own; the scripts' ``hold_globals`` must balance it.
"""
import ctypes
import functools
import gc
import importlib
import json
import os
import struct
import subprocess
import sys
import textwrap

import pytest

from railjoint.solvers.cosim import contract
from railjoint.solvers.cosim.slave import Slave, release_interpreter_state

PY_STATE = "_ZN12_GLOBAL__N_17pyStateE"  # (anonymous namespace)::pyState


@functools.lru_cache(maxsize=None)  # at exit the unzipped FMUs' files are gone
def elf_symbol(path, name: str) -> int:
    """``st_value`` of the symbol ``name`` in the ``.symtab`` of the ELF64 file ``path``."""
    data = open(path, "rb").read()
    assert data[:4] == b"\x7fELF" and data[4] == 2, f"{path} is not an ELF64 file"
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind != 2:  # SHT_SYMTAB
            continue
        strtab = sections[link][4]
        for at in range(offset, offset + size, entsize):
            st_name, _, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", data, at)
            end = data.index(b"\0", strtab + st_name)
            if data[strtab + st_name:end] == name.encode():
                return st_value
    raise LookupError(f"{name} not in the symbol table of {path}")


def mapped_libraries() -> dict[str, int]:
    """``{path: load base}`` of the shared libraries mapped in this process."""
    bases = {}
    with open("/proc/self/maps") as maps:
        for line in maps:
            fields = line.split(maxsplit=5)
            path = fields[5].strip().removesuffix(" (deleted)") if len(fields) == 6 else ""
            if path.endswith(".so") and int(fields[2], 16) == 0:
                bases[path] = min(bases.get(path, 1 << 64), int(fields[0].split("-")[0], 16))
    return bases


def pythonfmu_states() -> dict[str, tuple[int, int]]:
    """``{library: (PyState pointer, control block)}`` of every mapped library with pythonfmu's
    ``pyState`` global (the FMUs' binaries)."""
    states = {}
    for path, base in mapped_libraries().items():
        try:
            offset = elf_symbol(path, PY_STATE)
        except (LookupError, AssertionError, OSError):
            continue
        states[os.path.basename(path)] = struct.unpack("<QQ", ctypes.string_at(base + offset, 16))
    return states


#: Run in a fresh process (no library of another test loaded): a run, or failing instances,
#: then the pyState of every pythonfmu library still mapped, as JSON on the last line.
PROBE = textwrap.dedent("""
    import atexit, json, sys
    sys.path.insert(0, {tests!r})
    if {mode!r} in ("unclosed", "foreign"):  # registered before railjoint.solvers.cosim.slave's atexit,
        atexit.register(lambda: print(json.dumps(sys.modules["test_exit_crash"].pythonfmu_states())))
    from test_exit_crash import pythonfmu_states
    from railjoint.solvers.cosim import contract
    from railjoint.solvers.cosim import master as cosim
    from railjoint import scenario
    from railjoint.solvers.cosim.slave import Slave, SlaveError
    fmus = json.loads({fmus!r})
    if {mode!r} == "foreign":  # an instance another host in this process keeps (as libcosim)
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(fmus["contact"])
        other = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmus["contact"]),
                          modelIdentifier=md.coSimulation.modelIdentifier)
        other.instantiate()
        assert pythonfmu_states()["RailjointContact.so"][0] != 0  # live until the end
        sys.exit(0)
    if {mode!r} == "unclosed":  # an instance an exception kept from close
        slave = Slave(fmus["contact"], "contact", contract.REQUIRED["contact"])
        assert pythonfmu_states()["RailjointContact.so"][0] != 0  # live until the end
        sys.exit(0)
    if {mode!r} == "run":
        s = scenario.load(None, ["simulation.duration=0.002"])
        cosim.run(s, fmus, progress=False)
    else:  # a vehicle freed normally, a track that fails fatally and is never freed
        vehicle = Slave(fmus["vehicle"], "vehicle", contract.REQUIRED["vehicle"])
        vehicle.close()
        track = Slave(fmus["track"], "track", contract.REQUIRED["track"])
        track.setup(0.0, 1.0)
        track.batch(("x1",)).set((-5.0,))  # off the track: fmi2Fatal at exit of initialization
        try:
            track.exit_initialization()
        except SlaveError as error:
            assert error.fatal
            track.close(failed=True)
    print(json.dumps(pythonfmu_states()))
""")


def _probe(fmus, mode):
    script = PROBE.format(tests=os.path.dirname(__file__), mode=mode,
                          fmus=json.dumps({k: str(v) for k, v in fmus.items()}))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_no_library_holds_its_interpreter_state_after_a_run(fmus):
    states = _probe(fmus, "run")
    # the vehicle's library stays loaded after fmi2FreeInstance's dlclose: it defined the
    # std::regex STB_GNU_UNIQUE symbols first, so glibc marked it NODELETE
    assert "RailjointVehicle.so" in states, states
    assert all(state == [0, 0] for state in states.values()), states


def test_a_fatally_failed_instance_releases_its_interpreter_state(fmus):
    states = _probe(fmus, "failed")
    assert "RailjointTrack.so" in states, states  # never freed, so still loaded
    assert all(state == [0, 0] for state in states.values()), states


def test_an_instance_never_closed_releases_its_interpreter_state_at_exit(fmus):
    states = _probe(fmus, "unclosed")
    assert "RailjointContact.so" in states, states
    assert all(state == [0, 0] for state in states.values()), states


def test_fmus_another_host_loaded_release_their_interpreter_state_at_exit(fmus):
    """An instance another host in the process keeps until exit (here fmpy's ``FMU2Slave``;
    libcosim and ecos in the SSP tests) is found among the mapped libraries and reset too."""
    states = _probe(fmus, "foreign")
    assert "RailjointContact.so" in states, states
    assert all(state == [0, 0] for state in states.values()), states


def test_release_is_skipped_for_a_library_without_pythonfmu():
    assert release_interpreter_state(ctypes.CDLL(None)) is False  # this process: no such export


#: The workaround's lists of the script dicts (each entry balances one release by findClass).
HOLDERS = {"vehicle": "railjoint_vehicle.script_globals", "track": "railjoint_track.adapter",
           "contact": "railjoint_contact.script_globals"}


def _spare_references(namespace: dict, workaround: list) -> int:
    """``namespace``'s reference count (less this call's own) minus the references that
    gc-tracked objects other than the ``workaround`` list hold: the count left to the list.
    pythonfmu's unowned release lowers it by one per instantiation, each ``hold_globals`` entry
    raises it by one; at zero the dict would be freed while its functions still use it."""
    gc.collect()
    held = sum(1 for holder in gc.get_referrers(namespace) if holder is not workaround
               for item in gc.get_referents(holder) if item is namespace)
    return sys.getrefcount(namespace) - 2 - held  # the argument and getrefcount's own


@pytest.mark.parametrize("name", ("vehicle", "track", "contact"))
def test_many_instantiations_keep_the_script_dict_balanced(fmus, name):
    def instantiate_and_free():
        slave = Slave(fmus[name], name, contract.REQUIRED[name])
        slave.close()

    instantiate_and_free()
    namespace = sys.modules[f"railjoint_{name}_fmu"].__dict__
    workaround = importlib.import_module(HOLDERS[name])._script_globals
    before = _spare_references(namespace, workaround)
    for _ in range(10):
        instantiate_and_free()
    assert _spare_references(namespace, workaround) == before >= 1
