"""Errors that the CLI turns into one-line messages (exit code 2)."""

from __future__ import annotations


class RoverOptError(Exception):
    """Base class of every error rover_opt reports to a user."""


class ConfigError(RoverOptError):
    """A configuration or study file is invalid.

    Parameters
    ----------
    source : str
        The file (or "<dict>" for descriptions built in Python).
    key : str
        Dotted path of the offending key, e.g. ``parameters.l3``.
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key, self.message = source, key, message
        super().__init__(f"{source}: {key}: {message}")


class AssemblyError(RoverOptError):
    """The closed-chain linkage cannot be assembled at a contact abscissa.

    Parameters
    ----------
    loop : str
        The closure with the largest residual.
    x_ref : float
        Reference wheel contact abscissa, m.
    detail : str, optional
        E.g. the residual.
    source : str, optional
        The file whose design it is (the rover's, or a study's); prefixes the message.
    """

    def __init__(self, loop: str, x_ref: float, detail: str = "", source: str | None = None):
        self.loop, self.x_ref, self.detail, self.source = loop, x_ref, detail, source
        msg = f"linkage cannot be assembled at x2 = {x_ref:.4f} m: loop '{loop}' does not close"
        msg += f" ({detail})" if detail else ""
        super().__init__(f"{source}: {msg}" if source else msg)


class SolverError(RoverOptError):
    """A numerical solver failed where it should not (never swallowed)."""


class SweepInterrupted(RoverOptError):
    """A sweep stopped before its end (a worker died); finished points are in the store."""
