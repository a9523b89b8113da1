"""The error every backend raises: the hardware (or its stand-in) did not do what was asked."""

from __future__ import annotations

from ..errors import NbvsError


class BackendError(NbvsError, RuntimeError):
    """The hardware (or its stand-in) did not do what was asked; the message says what."""
