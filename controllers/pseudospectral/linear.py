"""Dense linear solves that reuse a previous LU factorisation.

Successive Newton / quasi-linearization iterations, and successive receding-horizon decisions,
solve systems whose matrices differ little. :class:`ReusedLUSolver` keeps the LU factors of the
last matrix it factored and solves a new system by iterative refinement preconditioned with them
(z <- z + LU_old^{-1} (b - M z)); it factors afresh when refinement does not reach a backward
error at rounding level within a few sweeps. The answer is the direct solve's to rounding; only
the cost changes (one matrix-vector product and one pair of triangular solves per sweep instead
of an O(n^3) factorisation).
"""

import numpy as np
from scipy.linalg import lapack

__all__ = ["ReusedLUSolver", "SingularMatrixError"]


class SingularMatrixError(np.linalg.LinAlgError):
    """The matrix is exactly singular to working precision."""


class ReusedLUSolver:
    """Solve M z = b, reusing the LU factors of an earlier M as a preconditioner.

    Parameters
    ----------
    max_sweeps : int
        Refinement sweeps allowed before factoring the new matrix.
    backward_tol : float
        Accept z when ||b - M z||_inf <= backward_tol * (||M||_inf ||z||_inf + ||b||_inf).

    Attributes
    ----------
    factorizations, refinement_sweeps, solves : int
        Counters, for benchmarks and diagnostics.
    """

    def __init__(self, max_sweeps: int = 6, backward_tol: float = 64 * np.finfo(float).eps):
        self.max_sweeps = max_sweeps
        self.backward_tol = backward_tol
        self._lu = None
        self._piv = None
        self.factorizations = 0
        self.refinement_sweeps = 0
        self.solves = 0

    def solve(self, matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve ``matrix @ z = rhs``; raises :class:`SingularMatrixError` if singular."""
        self.solves += 1
        if self._lu is not None and self._lu.shape == matrix.shape:
            z, info = lapack.dgetrs(self._lu, self._piv, rhs)
            matrix_norm = np.abs(matrix).sum(axis=1).max()
            rhs_norm = np.abs(rhs).max()
            previous = np.inf
            for _ in range(self.max_sweeps):
                residual = rhs - matrix @ z
                size = np.abs(residual).max()
                if size <= self.backward_tol * (matrix_norm * np.abs(z).max() + rhs_norm):
                    return z
                if not size < 0.5 * previous:  # not contracting: the old factors are too far off
                    break
                previous = size
                self.refinement_sweeps += 1
                correction, info = lapack.dgetrs(self._lu, self._piv, residual)
                z = z + correction
        lu, piv, info = lapack.dgetrf(matrix)
        if info != 0:
            raise SingularMatrixError(f"matrix is singular (LAPACK dgetrf info = {info})")
        self._lu, self._piv = lu, piv
        self.factorizations += 1
        z, info = lapack.dgetrs(lu, piv, rhs)
        return z
