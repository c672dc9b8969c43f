"""Calling a constraint's ``casadi.Function`` on numbers, fast.

A ``casadi.Function`` called from Python converts every argument to a ``DM`` and back,
about 40 us per call - more than the arithmetic of most rows. :class:`Evaluator` uses
CasADi's buffer interface instead: numpy arrays are bound once as the function's input
and output memory, and each call only copies the arguments in (about 1 us). The
geometric method and the scan heuristic evaluate the very functions the optimisers use
this way.

An evaluator owns its buffers: it is not thread-safe, and the arrays it returns are
copies (the next call overwrites the buffers).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hrm_opt.exceptions import BadInputError

__all__ = ["Evaluator"]


class Evaluator:
    """Zero-copy numeric evaluation of a dense ``casadi.Function``.

    Parameters
    ----------
    function : casadi.Function
        Every input and output must be dense.

    Examples
    --------
    ``values = Evaluator(f)(x, p)`` returns one numpy array per output, shaped as the
    output (``(rows,)`` for a column, ``(rows, cols)`` otherwise).
    """

    def __init__(self, function: ca.Function):
        self.function = function
        n_in, n_out = function.n_in(), function.n_out()
        for i in range(n_in):
            if not function.sparsity_in(i).is_dense():
                raise BadInputError("inputs must be dense", field=function.name_in(i))
        for i in range(n_out):
            if not function.sparsity_out(i).is_dense():
                raise BadInputError("outputs must be dense", field=function.name_out(i))
        self._in = [np.zeros(function.nnz_in(i)) for i in range(n_in)]
        self._out = [np.zeros(function.nnz_out(i)) for i in range(n_out)]
        self._shape_in = [function.size_in(i) for i in range(n_in)]
        self._shape_out = [function.size_out(i) for i in range(n_out)]
        buf, self._trigger = function.buffer()
        for i, a in enumerate(self._in):
            buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            buf.set_res(i, memoryview(a))
        self._buf = buf  # keeps the bound memory alive

    def __call__(self, *args) -> list[np.ndarray]:
        if len(args) != len(self._in):
            raise BadInputError(
                f"{self.function.name()} takes {len(self._in)} inputs, got {len(args)}",
                field="args",
            )
        for i, (dst, x, (r, c)) in enumerate(zip(self._in, args, self._shape_in, strict=True)):
            a = np.asarray(x, dtype=float)
            if a.ndim == 2 and r > 1 and c > 1:
                if a.shape != (r, c):
                    raise BadInputError(
                        f"expected shape ({r}, {c}), got {a.shape}", field=self.function.name_in(i)
                    )
                dst[:] = np.ravel(a, order="F")
            else:
                dst[:] = a.reshape(-1)
        self._trigger()
        out = []
        for a, (r, c) in zip(self._out, self._shape_out, strict=True):
            out.append(a.copy() if c == 1 else a.reshape((r, c), order="F").copy())
        return out
