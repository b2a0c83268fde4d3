"""The one error a real sensor or model raises when it cannot be used on this machine.

It lives in dronevla_cli/errors.py (the cameras raise it too, and sit beside perception, not above it);
this name stays for the perception modules and their callers.
"""

from dronevla_cli.errors import UnavailableError

__all__ = ["UnavailableError"]
