"""The railjoint version: the installed distribution's (``importlib.metadata``, loaded on use)."""


def version() -> str:
    """``railjoint.__version__``, the CLI's ``--version`` and the FMUs' ``version``."""
    from importlib import metadata
    try:
        return metadata.version("railjoint")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        return "0+unknown"
