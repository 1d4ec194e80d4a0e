"""Dense linear solves that reuse a previous LU factorisation.

Successive Newton / quasi-linearization iterations, and successive receding-horizon decisions,
solve systems whose matrices differ little. :class:`ReusedLUSolver` keeps the LU factors of the
last matrix it factored and solves a new system by iterative refinement preconditioned with them
(z <- z + LU_old^{-1} (b - M z)); it factors afresh when refinement does not reach a backward
error at rounding level within a few sweeps. The answer is the direct solve's to rounding; only
the cost changes (one matrix-vector product and one pair of triangular solves per sweep instead
of an O(n^3) factorisation). (Factoring in single precision and refining, as LAPACK's dsgesv
does, was measured: the extra sweeps cost what the cheaper factorisation saves at these sizes.)

The triangular solves and the refinement loop run as one compiled call
(:func:`controllers.pseudospectral.linear_kernels.refine`) for float64 systems;
``use_kernels=False`` (and any other dtype) runs the numpy / LAPACK reference,
:meth:`ReusedLUSolver._refine`. The factorisation itself always is LAPACK's. Factors that keep
being reused (a receding-horizon chain reuses one factorisation over many decisions) get their
explicit inverse (LAPACK's dgetri, once): each sweep then applies it by one matrix-vector
product instead of two triangular solves, about half the cost at n ~ 100. The accepted solution
meets the same backward-error test either way.
"""

import numpy as np
from scipy.linalg import lapack

from controllers.pseudospectral import linear_kernels

__all__ = ["ReusedLUSolver", "SingularMatrixError"]


INVERSE_AFTER = 4
"""Successful refinements with one set of factors after which (compiled path) their explicit
inverse is formed: a cold solve, which refactors often, never pays for it."""
_NO_INVERSE = np.zeros((0, 0))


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
    use_kernels : bool
        Run the triangular solves and the refinement as compiled kernels for float64 systems
        (default); False runs the LAPACK / numpy reference.

    Attributes
    ----------
    factorizations, refinement_sweeps, solves : int
        Counters, for benchmarks and diagnostics.
    """

    def __init__(
        self,
        max_sweeps: int = 6,
        backward_tol: float = 64 * np.finfo(float).eps,
        *,
        use_kernels: bool = True,
    ):
        self.max_sweeps = max_sweeps
        self.backward_tol = backward_tol
        self.use_kernels = bool(use_kernels)
        self._lu = None
        self._piv = None
        self._factors = None  # the factors in C order, for the kernels
        self._inverse = _NO_INVERSE  # their explicit inverse, once they keep being reused
        self._reuses = 0  # successful refinements with the current factors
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
        compiled = self.use_kernels and _kernel_input(matrix, rhs)
        if compiled:
            rhs = np.ascontiguousarray(rhs)  # one compiled specialisation (a no-op mostly)
        if self._lu is not None and self._lu.shape == matrix.shape:
            z = self._refine_compiled(matrix, rhs) if compiled else self._refine(matrix, rhs)
            if z is not None:
                return z
        # Factor matrix^T: a C-ordered matrix is its transpose in Fortran order, so LAPACK needs
        # no transposing copy; the triangular solves then use the factors transposed.
        lu, piv, info = lapack.dgetrf(matrix.T, overwrite_a=overwrite_matrix)
        if info != 0:
            raise SingularMatrixError(f"matrix is singular (LAPACK dgetrf info = {info})")
        self._lu, self._piv = lu, piv
        self._inverse, self._reuses = _NO_INVERSE, 0
        self.factorizations += 1
        if compiled:
            self._factors = np.ascontiguousarray(lu)
            z = np.empty(rhs.shape[0])
            linear_kernels.lu_solve_transposed(self._factors, piv, rhs, z)
            return z
        self._factors = None
        return self._apply(rhs)

    def _apply(self, rhs):
        z, _ = lapack.dgetrs(self._lu, self._piv, rhs, trans=1)
        return z

    def _refine_compiled(self, matrix, rhs):
        """:meth:`_refine` as one compiled call (same rule, same counters)."""
        if self._factors is None:  # factored by the reference path
            self._factors = np.ascontiguousarray(self._lu)
        if self._reuses == INVERSE_AFTER and not self._inverse.size:
            self._inverse = _explicit_inverse(self._lu, self._piv)
        ok, z, sweeps = linear_kernels.refine(
            self._factors,
            self._piv,
            self._inverse,
            matrix,
            rhs,
            self.max_sweeps,
            self.backward_tol,
        )
        self.refinement_sweeps += sweeps
        self._reuses += ok
        return z if ok else None

    def _refine(self, matrix, rhs):
        """Iterative refinement with the stored factors: z, or None when it would not converge
        within the sweeps left (judged from the contraction of the residual). The reference of
        :func:`controllers.pseudospectral.linear_kernels.refine`."""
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


def _kernel_input(matrix, rhs) -> bool:
    """Whether the kernels take this system: a C-ordered float64 matrix and a float64 vector."""
    return (
        matrix.dtype == np.float64
        and rhs.dtype == np.float64
        and rhs.ndim == 1
        and matrix.flags.c_contiguous
    )


def _explicit_inverse(lu: np.ndarray, piv: np.ndarray) -> np.ndarray:
    """M⁻¹ in C order from dgetrf's factors of Mᵀ (empty if LAPACK's dgetri fails)."""
    inverse_t, info = lapack.dgetri(lu, piv)
    if info != 0:
        return _NO_INVERSE
    return np.ascontiguousarray(inverse_t.T)
