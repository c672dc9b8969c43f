"""The contract every constraint fulfils: one CasADi definition, derivatives and numbers from it.

A :class:`Constraint` is one family of rows ``lb <= g(x; p) <= ub`` of the path or IK
problem (by default ``g >= 0``, or ``g = 0`` for equalities; :meth:`Constraint.bounds`).
Its subclass writes the rows once, as a CasADi ``SX`` expression of named inputs
(:attr:`Constraint.inputs`, with shapes and units); from that one expression come

* :attr:`Constraint.function` - the ``casadi.Function`` of the rows, which the NLP and
  QP formulations call on their decision variables;
* :meth:`Constraint.jacobian_function` and :meth:`Constraint.hessian_function` -
  derived by CasADi's algorithmic differentiation, never written by hand;
* :meth:`Constraint.evaluate` - the same function called on numbers (numpy in, numpy
  out), which the geometric method and the heuristics use instead of a second,
  hand-written formula.

Every constraint class has an instance in :func:`hrm_opt.constraints.registry` with an
example input (:meth:`Constraint.example`); one test checks the Jacobian and the Hessian
of every one of them against central finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = ["Arg", "Constraint"]


@dataclass(frozen=True)
class Arg:
    """One input of a constraint function.

    Attributes
    ----------
    name : str
    shape : (int, int)
        CasADi shape (rows, columns); points are columns or rows as documented.
    units : str
        ``"m"``, ``"rad"``, ``"-"``, ...
    """

    name: str
    shape: tuple[int, int]
    units: str = "m"


class Constraint:
    """Base class: subclasses set :attr:`name`, :attr:`equality`, :attr:`units`,
    :attr:`inputs` and implement :meth:`expression`.

    Attributes
    ----------
    name : str
        Row family (``"link"``, ``"bend"``, ``"goal"``, ``"clearance"``, ...).
    equality : bool
        Rows are ``g = 0`` (else ``g >= 0``).
    units : str
        Units of the row values.
    inputs : tuple of Arg
        The function's inputs, in call order.
    """

    name: str = "constraint"
    equality: bool = False
    units: str = "-"
    inputs: tuple[Arg, ...] = ()

    def expression(self, *symbols: ca.SX) -> ca.SX:  # pragma: no cover - interface
        """The rows as a column ``SX`` expression of the input symbols."""
        raise NotImplementedError

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lb, ub)`` of the rows, shapes ``(m,)``: ``(0, inf)``, or ``(0, 0)`` for an
        equality; subclasses with other bounds override it."""
        lb = np.zeros(self.n_rows)
        ub = lb.copy() if self.equality else np.full(self.n_rows, np.inf)
        return lb, ub

    # ------------------------------------------------------------------ built once
    @cached_property
    def symbols(self) -> list[ca.SX]:
        return [ca.SX.sym(a.name, *a.shape) for a in self.inputs]

    @cached_property
    def function(self) -> ca.Function:
        """``casadi.Function``: inputs (:attr:`inputs`) -> rows ``(m, 1)``."""
        value = self.expression(*self.symbols)
        return ca.Function(
            self.name, self.symbols, [value], [a.name for a in self.inputs], ["value"]
        )

    @property
    def n_rows(self) -> int:
        return int(self.function.size1_out(0))

    def jacobian_function(self, wrt: str | None = None) -> ca.Function:
        """``d rows / d input`` for the named input (default: all inputs stacked, as
        column vectors in :attr:`inputs` order), by CasADi's AD."""
        return self._jacobian(wrt)

    def _wrt(self, wrt: str | None) -> ca.SX:
        if wrt is None:
            return ca.vertcat(*[ca.vec(s) for s in self.symbols])
        for a, s in zip(self.inputs, self.symbols, strict=True):
            if a.name == wrt:
                return ca.vec(s)
        raise BadInputError(
            f"no input {wrt!r}; inputs: {', '.join(a.name for a in self.inputs)}", field="wrt"
        )

    def _jacobian(self, wrt):
        key = ("jac", wrt)
        cache = self.__dict__.setdefault("_derivatives", {})
        if key not in cache:
            x = self._wrt(wrt)
            value = self.function(*self.symbols)
            cache[key] = ca.Function(f"jac_{self.name}", self.symbols, [ca.jacobian(value, x)])
        return cache[key]

    def hessian_function(self, wrt: str | None = None) -> ca.Function:
        """``d^2 (w . rows) / d input^2`` for row weights ``w`` (the last input), by AD."""
        key = ("hess", wrt)
        cache = self.__dict__.setdefault("_derivatives", {})
        if key not in cache:
            x = self._wrt(wrt)
            w = ca.SX.sym("w", self.n_rows)
            value = self.function(*self.symbols)
            H, _ = ca.hessian(ca.dot(w, value), x)
            cache[key] = ca.Function(f"hess_{self.name}", [*self.symbols, w], [H])
        return cache[key]

    # ------------------------------------------------------------------ numbers
    def evaluate(self, *args) -> np.ndarray:
        """The rows at numeric inputs, shape ``(m,)`` - the same function, called on numbers."""
        return np.asarray(self.function(*args), dtype=float).reshape(-1)

    def example(self, rng: np.random.Generator) -> list[np.ndarray]:  # pragma: no cover
        """A valid numeric input (for the finite-difference test of the registry)."""
        raise NotImplementedError
