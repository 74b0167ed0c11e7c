"""The optional ``mujoco`` package, imported on first use with a one-line error when it is
missing (docs/model.md §13)."""

from __future__ import annotations

from typing import Any

from rover_opt.core.errors import UsageError


def import_mujoco() -> Any:
    """The ``mujoco`` package, imported on first use.

    Returns
    -------
    module
        ``mujoco``.

    Raises
    ------
    UsageError
        One line saying how to install it, when it is not installed.
    """
    try:  # MuJoCo (optional, heavy) loads only for the commands that use it
        import mujoco
    except ImportError:
        raise UsageError("this command needs the mujoco package: pip install "
                         "'rover_opt[mujoco]' (or pip install mujoco)") from None
    return mujoco
