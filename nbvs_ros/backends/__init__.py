"""Hardware backends of the z-piezo driver: ``sim`` (the sim_plant over topics), later DAQs."""

from __future__ import annotations

from .base import Backend, BackendError

BACKENDS = ("sim",)


def make_backend(name: str, node, **options) -> Backend:
    """Instantiate the backend called ``name`` for ``node`` (a rclpy node)."""
    if name == "sim":
        from .sim import SimBackend

        return SimBackend(node, **options)
    raise BackendError(f"unknown backend {name!r}; available: {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "Backend", "BackendError", "make_backend"]
