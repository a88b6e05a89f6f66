"""Small helpers used across railjoint, each written once: atomic writes, relative change,
markdown tables, CSV, the contact-force predictor, the progress-bar throttle, paper constants.

Imports only the standard library.
"""
import csv
import os
import shutil
import tempfile
import uuid
from contextlib import contextmanager
from pathlib import Path

from . import interrupts

#: Maximum contact force [kN] per elements per bay 1-7 in the paper's Table 1 (Grossoni et al.
#: 2015, for its own unpublished parameters: a trend to compare, not values).
PAPER_TABLE1_FORCE_KN = (375.1, 389.7, 387.7, 385.8, 384.7, 383.7, 383.0)
#: Steps between progress-bar updates (one tqdm call per step would cost more than the step).
PROGRESS_EVERY = 1000


# --- files -------------------------------------------------------------------------------------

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
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(header)
        for row in rows:
            writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v for v in row])


# --- numbers and text --------------------------------------------------------------------------

def relative_change(reference, value):
    """The relative change from ``reference`` to ``value``, ``value / reference - 1``; None if
    either is None."""
    return None if value is None or reference is None else value / reference - 1.0


def markdown_table(header, rows) -> str:
    """A markdown table of ``header`` and ``rows`` (cells as ``str``)."""
    out = ["| " + " | ".join(map(str, header)) + " |", "|" + " --- |" * len(header)]
    out += ["| " + " | ".join(map(str, row)) + " |" for row in rows]
    return "\n".join(out)


class _Hidden:
    """A progress bar that shows nothing (what :func:`progress_bar` gives when it is off)."""

    def update(self, steps: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, shown: bool, unit: str = "step"):
    """A tqdm bar over ``total`` units when ``shown``, else one that does nothing: a disabled
    tqdm still creates its multiprocessing lock (0.1-0.2 s in a fresh process)."""
    if not shown:
        return _Hidden()
    from tqdm import tqdm
    return tqdm(total=total, unit=unit, mininterval=0.5, leave=False)


def tick(bar, step: int) -> None:
    """Advance the progress ``bar`` by :data:`PROGRESS_EVERY` after every that many steps."""
    if step % PROGRESS_EVERY == PROGRESS_EVERY - 1:
        bar.update(PROGRESS_EVERY)
