"""CasADi Functions evaluated from numpy without DM conversions (``Function.buffer``).

Calling a CasADi ``Function`` from Python with numpy arrays builds a ``DM`` per input
and output: about 43 us per call of a small SX Function here, against 1.6 us through
the buffer API (measured, casadi 3.8.2, a 50-input SX Function). The planner calls such
Functions inside IPOPT's callbacks (the collision sources' poses and their Jacobian at
every iterate) and in its numeric checks, so the difference is a share of every solve.

``BufferedFunction(fn)`` owns one input buffer per input (dense, column-major) and one
output buffer per output (its structural nonzeros, in CasADi's CCS order; with
``dense=True`` every output is returned dense, column-major, its structural zeros
filled in); ``__call__`` copies the inputs in, evaluates, and returns the output buffers
themselves: they are overwritten by the next call (copy what you keep). Not thread-safe:
one instance per thread.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedFunction:
    """``fn`` evaluated into numpy buffers (module docstring)."""

    def __init__(self, fn: ca.Function, *, dense: bool = False):
        self.fn = fn
        self.n_in = fn.n_in()
        self._args = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(j)) for j in range(fn.n_out())]
        # dense outputs of a sparse pattern: (nonzero buffer, dense array, linear index)
        self._scatter = []
        if dense:
            for j in range(fn.n_out()):
                sp = fn.sparsity_out(j)
                if not sp.is_dense():
                    rows, cols = triplets(sp)
                    self._scatter.append((j, np.zeros(sp.numel()), rows + cols * sp.size1()))
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for j, r in enumerate(self.outputs):
            self._buf.set_res(j, memoryview(r))

    def __call__(self, *args) -> list[np.ndarray]:
        """Evaluate at ``args`` (array-likes of each input's size, column-major); returns
        the output buffers (structural nonzeros), valid until the next call."""
        if len(args) != self.n_in:
            raise TypeError(f"{self.fn.name()} takes {self.n_in} inputs, got {len(args)}")
        for buf, a in zip(self._args, args, strict=True):
            if buf.size:
                buf[:] = np.ravel(a, order="F")
        self._eval()
        if not self._scatter:
            return self.outputs
        out = list(self.outputs)
        for j, full, index in self._scatter:
            full[index] = self.outputs[j]
            out[j] = full
        return out


def triplets(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the structural nonzeros of ``sp``, in CCS (column-major)
    order: ``dense[rows, cols] = nonzeros``."""
    rows, cols = sp.get_triplet()
    return np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)


__all__ = ["BufferedFunction", "triplets"]
