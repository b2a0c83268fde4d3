"""Errors that more than one leaf raises (cameras/, perception/, vla/): below them all, so none climbs.

    from dronevla_cli.errors import UnavailableError
    raise UnavailableError("pyrealsense2 is not installed: pip install 'dronevla[perception]'")
"""


class UnavailableError(RuntimeError):
    """A real camera, detector or pose model cannot be used here: `str()` says why and how to fix it."""
