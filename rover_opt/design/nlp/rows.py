"""A registry of the NLP's constraint rows: every block is added once with its name, its
expression, its Jacobian and its bounds, and g, lbg/ubg, the Jacobian, the multiplier
slices and the row names of diagnostics all follow from it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class RowBlock:
    """A contiguous block of constraint rows ``lb ≤ g ≤ ub``.

    Attributes
    ----------
    name : str
    rows : slice
        Its position in the whole constraint vector.
    lb, ub : ndarray
    label : callable
        ``label(k)``: a readable name of the block's row k (for diagnostics).
    """

    name: str
    rows: slice
    lb: np.ndarray
    ub: np.ndarray
    label: Callable[[int], str]


class RowRegistry:
    """Blocks of rows in the order they are added."""

    def __init__(self) -> None:
        self._blocks: dict[str, RowBlock] = {}
        self._g: list[ca.MX] = []
        self._jac: list[ca.MX] = []
        self.size = 0

    def add(self, name: str, g: ca.MX, jac: ca.MX, lb: float | np.ndarray,
            ub: float | np.ndarray, label: Callable[[int], str] | None = None) -> slice:
        """Append a block; scalars ``lb``/``ub`` apply to every row. Returns its slice."""
        if name in self._blocks:
            raise ValueError(f"row block {name!r} added twice")
        n = g.shape[0]
        if jac.shape[0] != n:
            raise ValueError(f"row block {name!r}: {n} rows but a Jacobian of {jac.shape[0]}")
        lb = np.broadcast_to(np.asarray(lb, dtype=float), (n,)).copy()
        ub = np.broadcast_to(np.asarray(ub, dtype=float), (n,)).copy()
        rows = slice(self.size, self.size + n)
        self._blocks[name] = RowBlock(name, rows, lb, ub,
                                      label or (lambda k, _n=name: f"{_n}[{k}]"))
        self._g.append(g)
        self._jac.append(jac)
        self.size += n
        return rows

    def __getitem__(self, name: str) -> slice:
        """The rows of block ``name``."""
        return self._blocks[name].rows

    @property
    def blocks(self) -> list[RowBlock]:
        return list(self._blocks.values())

    @property
    def g(self) -> ca.MX:
        return ca.vertcat(*self._g)

    @property
    def jacobian(self) -> ca.MX:
        return ca.vertcat(*self._jac)

    @property
    def lbg(self) -> np.ndarray:
        return np.concatenate([b.lb for b in self._blocks.values()])

    @property
    def ubg(self) -> np.ndarray:
        return np.concatenate([b.ub for b in self._blocks.values()])

    def label(self, i: int) -> str:
        """The name of row ``i`` of the whole constraint vector."""
        for b in self._blocks.values():
            if b.rows.start <= i < b.rows.stop:
                return b.label(i - b.rows.start)
        raise IndexError(i)
