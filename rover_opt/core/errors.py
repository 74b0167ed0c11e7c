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

    def __reduce__(self):  # raised in a sweep's worker, it crosses back to the parent
        return (type(self), (self.source, self.key, self.message))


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
    ref_name : str
        How the reference abscissa is called in the message (``x_<reference wheel>``).
    """

    def __init__(self, loop: str, x_ref: float, detail: str = "", source: str | None = None,
                 ref_name: str = "x_ref"):
        self.loop, self.x_ref, self.detail = loop, x_ref, detail
        self.source, self.ref_name = source, ref_name
        msg = (f"linkage cannot be assembled at {ref_name} = {x_ref:.4f} m: loop '{loop}' "
               "does not close")
        msg += f" ({detail})" if detail else ""
        super().__init__(f"{source}: {msg}" if source else msg)

    def __reduce__(self):
        return (type(self), (self.loop, self.x_ref, self.detail, self.source, self.ref_name))


class FlagError(ConfigError):
    """A command-line flag has a value that is not allowed."""

    def __init__(self, flag: str, message: str):
        self.source, self.key, self.message = "<command line>", flag, message
        RoverOptError.__init__(self, f"{flag}: {message}")

    def __reduce__(self):
        return (type(self), (self.key, self.message))


class ArgumentError(RoverOptError, ValueError):
    """An argument of a library call has a value that is not allowed. ``name`` is the
    parameter's name; the CLI reports it as the flag of the same name (``--name``).

    Parameters
    ----------
    name : str
        The parameter, as the function's signature spells it (e.g. ``workers``).
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, name: str, message: str):
        self.name, self.message = name, message
        super().__init__(f"{name}: {message}")

    def __reduce__(self):
        return (type(self), (self.name, self.message))

    @property
    def flag(self) -> str:
        """The command-line flag of the parameter: ``--`` and its name, ``_`` as ``-``."""
        return "--" + self.name.replace("_", "-")


class UsageError(RoverOptError):
    """The command line cannot be parsed (argparse's complaint, on one line)."""


class SolverError(RoverOptError):
    """A numerical solver failed where it should not (never swallowed); exit code 3."""


class WorkerFailed(SolverError):
    """A sweep's worker died or crashed; the finished points are in the store (exit code 3)."""


class SweepIncomplete(RoverOptError):
    """A sweep cannot go on for a computed reason, e.g. its end points did not solve
    (exit code 1, like any negative outcome)."""
