"""Dense linear solves that reuse a previous LU factorisation.

Successive Newton / quasi-linearization iterations, and successive receding-horizon decisions,
solve systems whose matrices differ little. :class:`ReusedLUSolver` keeps the LU factors of the
last matrix it factored and solves a new system by iterative refinement preconditioned with them
(z <- z + LU_old^{-1} (b - M z)); it factors afresh when refinement does not reach a backward
error at rounding level within a few sweeps. The answer is the direct solve's to rounding; only
the cost changes (one matrix-vector product and one pair of triangular solves per sweep instead
of an O(n^3) factorisation). (Factoring in single precision and refining, as LAPACK's dsgesv
does, was measured: the extra sweeps cost what the cheaper factorisation saves at these sizes.)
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

    def solve(
        self, matrix: np.ndarray, rhs: np.ndarray, *, overwrite_matrix: bool = False
    ) -> np.ndarray:
        """Solve ``matrix @ z = rhs``; raises :class:`SingularMatrixError` if singular.

        ``overwrite_matrix=True`` lets the factorisation reuse the memory of a C-ordered
        ``matrix`` (its content is then undefined).
        """
        self.solves += 1
        if self._lu is not None and self._lu.shape == matrix.shape:
            z = self._refine(matrix, rhs)
            if z is not None:
                return z
        # Factor matrix^T: a C-ordered matrix is its transpose in Fortran order, so LAPACK needs
        # no transposing copy; the triangular solves then use the factors transposed.
        lu, piv, info = lapack.dgetrf(matrix.T, overwrite_a=overwrite_matrix)
        if info != 0:
            raise SingularMatrixError(f"matrix is singular (LAPACK dgetrf info = {info})")
        self._lu, self._piv = lu, piv
        self.factorizations += 1
        return self._apply(rhs)

    def _apply(self, rhs):
        z, _ = lapack.dgetrs(self._lu, self._piv, rhs, trans=1)
        return z

    def _refine(self, matrix, rhs):
        """Iterative refinement with the stored factors: z, or None when it would not converge
        within the sweeps left (judged from the contraction of the residual)."""
        z = self._apply(rhs)
        rhs_norm = np.abs(rhs).max()
        matrix_norm = None
        previous = rhs_norm  # the residual of z = 0
        sweeps = 0
        while True:
            residual = rhs - matrix @ z
            size = np.abs(residual).max()
            if size <= self.backward_tol * rhs_norm:  # implies the test below; no norm needed
                return z
            contraction = size / previous
            if not contraction < 0.5 or sweeps == self.max_sweeps:
                return None
            if matrix_norm is None:
                matrix_norm = np.abs(matrix).sum(axis=1).max()
            target = self.backward_tol * (matrix_norm * np.abs(z).max() + rhs_norm)
            if size <= target:
                return z
            if size * contraction ** (self.max_sweeps - sweeps) > target:
                return None  # too slow: the factors are too far off
            previous = size
            sweeps += 1
            self.refinement_sweeps += 1
            z = z + self._apply(residual)
