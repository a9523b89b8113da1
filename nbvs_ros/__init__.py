"""nbvs_ros: nanoscale broadband viscoelastic spectroscopy on a ROS 2 node graph."""

from __future__ import annotations

#: The package version (package.xml's), looked up on first use by :func:`__getattr__`.
__version__: str


def __getattr__(name: str) -> str:
    """``nbvs_ros.__version__``, read from the installed metadata when first asked for.

    The one version string is package.xml's (setup.py copies it into the metadata); a source
    tree never installed says ``0+unknown``.  Read lazily: the metadata lookup scans every
    installed distribution (~40 ms), which a node or command that never reports its version
    would pay at every start.
    """
    if name != "__version__":
        raise AttributeError(f"module 'nbvs_ros' has no attribute {name!r}")
    # only when asked for: the scan is what this module avoids at import
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        value = version("nbvs_ros")
    except PackageNotFoundError:
        value = "0+unknown"
    globals()["__version__"] = value
    return value
