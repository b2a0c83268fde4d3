"""The one error a real sensor or model raises when it cannot be used on this machine."""


class UnavailableError(RuntimeError):
    """A real camera, detector or pose model cannot be used here: `str()` says why and how to fix it."""
