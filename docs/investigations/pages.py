"""What each investigation script does last: write its page atomically and say how long it took."""
import time

from railjoint.atomic import write_atomic


def write_page(path, make_page) -> None:
    """``make_page()`` (the page's Markdown) written to ``path`` through a temporary file."""
    started = time.perf_counter()
    write_atomic(path, make_page().encode())
    print(f"wrote {path} in {time.perf_counter() - started:.0f} s")
