"""Atomic writes, the one way railjoint writes a file: a temporary name beside the target,
moved into place with ``os.replace`` on success and removed on failure, so a failed or
interrupted writer never leaves a half-written file."""
import csv
import os
import shutil
import tempfile
import uuid
from contextlib import contextmanager
from pathlib import Path

from . import interrupts


@contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` (unique to this process and call, not yet created, so
    the file gets the umask's permissions) to write; on success it replaces ``path`` in one
    ``os.replace``, on failure it is removed.  The folder is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.partial")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through :func:`atomic_path`; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


@contextmanager
def staged_folder(out_dir, inside: bool = False):
    """A temporary folder (beside ``out_dir``, or inside it) to write files into; on success each
    item is moved into ``out_dir`` with ``os.replace``, so a failed or interrupted writer never
    leaves a half-written file there.  The staging folder is always removed."""
    out_dir = Path(out_dir)
    parent = out_dir if inside else out_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=parent))
    try:
        yield staging
        with interrupts.deferred():  # Ctrl-C never leaves a mix of files
            out_dir.mkdir(exist_ok=True)
            for item in staging.iterdir():
                os.replace(item, out_dir / item.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_csv(path, header, rows) -> None:
    """A CSV of ``header`` and ``rows`` (sequences): floats as ``repr`` (round-trip exact),
    None as an empty cell."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(header)
        for row in rows:
            writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v for v in row])
