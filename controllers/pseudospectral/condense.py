"""Condensed solve of the collocated linear system of one Newton / quasi-linearization iteration.

The system couples the nodal states x_i and costates lam_i (i = 0..N) through

    x-rows:   (D x)_i - A~_i x_i + W_i lam_i = c_i           (i >= 1; x_0 = x(t) at i = 0)
    lam-rows: (D lam)_i + G^_i x_i + A~_i^T lam_i = d_i     (i < N; lam_N - F x_N = g at i = N)

where D is dense and every other term is local to a node. Mechanical models are mostly kinematic
pairs: a state p whose rate is another state v (row p of A is the unit row e_v and row p of B is
zero at every node, e.g. theta' = omega). Then the x-rows of p say x_v = D x_p and the lam-rows of
v say lam_p = -(D lam_v + local terms): both sets of unknowns are eliminated exactly, and the
system that is factored has 2 (n - q) (N + 1) unknowns instead of 2 n (N + 1) for q pairs.

Layout. Equations and unknowns are grouped by component (all nodes of one component together)
and permuted to [kept | eliminated]:

    kept equations    [x-rows of V, lam-rows of P, x-rows of O, lam-rows of O]
    kept unknowns     [x of P,      lam of V,      x of O,      lam of O]
    eliminated eqs    [x-rows of P, lam-rows of V]
    eliminated unks   [x of V,      lam of P]

(P, V: positions and velocities of the pairs, O: the other components). Two boundary rows are
exchanged so that the elimination is exact at the end nodes too: the x-row of p at node 0 is
x_{0,v} = x(t)_v and the lam-row of v at node N is lam_{N,p} - (F x_N)_p = g_p, and vice versa.
In this order the boundary rows are unit rows at matching positions, and the system is

    M = G + blockdiag_i(L_i),

G the dense part (D with row 0 zeroed on the x-rows, D with row N zeroed on the lam-rows, each
on the unknown of the same component) and L_i the 2n x 2n node-local coefficients. The
eliminated block of L is [[S, 0], [C, I]] with S = diag(+1 at node 0, -1 elsewhere), so its inverse
Lambda = [[S, 0], [-C S, I]] is node-local and exact, and the Schur complement

    M_YY - M_YE Lambda M_EY

splits into a part that depends on the grid only (D^2 blocks, precomputed), node-local terms,
row and column scalings of D, and q^2 products D diag(.) D: it is assembled in O(q^2 N^3 + n^2
N^2) without forming M. The factored matrix has its rows node by node and its columns
component by component (the row order only changes LU's pivot order, and it lets the node-local
terms be written with batched products). With no pairs (q = 0) the same code assembles the full
system, which is the fallback for models without kinematic structure.

The assembly and the back-substitution run as compiled kernels
(:mod:`controllers.pseudospectral.condense_kernels`) for real coefficients;
``use_kernels=False`` (and complex input) runs the numpy reference,
:meth:`CondensedSystem._solve_numpy`.
"""

import numpy as np

from controllers.pseudospectral import condense_kernels

__all__ = ["CondensedCollocation", "CondensedSystem", "kinematic_pairs"]


def kinematic_pairs(a: np.ndarray, b: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Pairs (p, v) with A[:, p, :] = e_v and B[:, p, :] = 0 at every node (x_p' = x_v exactly).

    Positions and velocities are kept disjoint (a chain x_0' = x_1, x_1' = x_2 keeps its first
    pair), and a velocity is used once.
    """
    if not (np.isrealobj(a) and np.isrealobj(b)):
        return ()
    if _float64_stacks(a, b):
        velocity = condense_kernels.kinematic_candidates(a, b)
    else:
        velocity = _kinematic_candidates_numpy(a, b)
    pairs, used = [], set()
    for p in np.flatnonzero(velocity >= 0):
        v = int(velocity[p])
        if p != v and p not in used and v not in used:
            pairs.append((int(p), v))
            used.update((int(p), v))
    return tuple(pairs)


def _float64_arrays(arrays) -> bool:
    return all(type(v) is np.ndarray and v.dtype == np.float64 for v in arrays)


def _float64_stacks(*arrays) -> bool:
    """Whether the kernels take these Jacobians: float64 arrays (K, n, .)."""
    return all(isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim == 3 for v in arrays)


def _kinematic_candidates_numpy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The numpy reference of :func:`condense_kernels.kinematic_candidates
    <controllers.pseudospectral.condense_kernels.kinematic_candidates>`: per state p the v with
    A[:, p, :] = e_v and B[:, p, :] = 0 at every node, else -1."""
    is_one = np.all(a == 1.0, axis=0)
    is_zero = np.all(a == 0.0, axis=0)
    candidates = (
        (is_one.sum(axis=1) == 1) & np.all(is_one | is_zero, axis=1) & ~np.any(b, axis=(0, 2))
    )
    return np.where(candidates, np.argmax(is_one, axis=1), -1)


class CondensedCollocation:
    """Layout of the condensed system for one grid and one set of kinematic pairs.

    Everything that depends only on the grid and the pairs is computed once, here (the solver
    caches one instance per grid and pairs); :meth:`bind` attaches the boundary data of a solve.

    Parameters
    ----------
    diff : ndarray (K, K)
        The differentiation matrix of the nodes, scaled to the horizon ((2 / T) D).
    n_states : int
    pairs : tuple of (p, v)
        Kinematic pairs, as returned by :func:`kinematic_pairs`.
    """

    def __init__(self, diff: np.ndarray, n_states: int, pairs: tuple[tuple[int, int], ...]):
        k, n = diff.shape[0], n_states
        positions = [p for p, _ in pairs]
        velocities = [v for _, v in pairs]
        others = [c for c in range(n) if c not in positions and c not in velocities]
        q, o = len(pairs), len(others)
        r = 2 * (n - q)
        self.pairs, self.n, self.k, self.q, self.kept = pairs, n, k, q, r
        self.positions = np.array(positions, dtype=int)
        self._velocities = np.array(velocities, dtype=int)
        self._a_rows = (self.positions[:, None] * n + np.arange(n)).ravel()
        self._unit_rows = np.eye(n)[velocities].ravel()
        lam = [n + c for c in range(n)]
        # Original index (x: 0..n-1, lam: n..2n-1) of each permuted equation and unknown. The
        # eliminated unknown e is coupled to the kept rows e, and the eliminated rows e to the
        # kept unknown e, through the dense matrix d_stack[e].
        row_comp = np.array(
            velocities + [lam[p] for p in positions] + others + [lam[c] for c in others]
            + positions + [lam[v] for v in velocities],
            dtype=int,
        )  # fmt: skip
        unk_comp = np.array(
            positions + [lam[v] for v in velocities] + others + [lam[c] for c in others]
            + velocities + [lam[p] for p in positions],
            dtype=int,
        )  # fmt: skip
        self.inverse_unk = np.argsort(unk_comp)
        self.gather = self._gather_index(row_comp, unk_comp)

        d_x = diff.copy()
        d_x[0] = 0.0  # the x-rows of node 0 are boundary rows
        d_lam = diff.copy()
        d_lam[-1] = 0.0  # the lam-rows of node N are boundary rows
        self.d_x, self.d_lam = d_x, d_lam
        self.d_stack = np.stack([d_x] * q + [d_lam] * q) if q else np.zeros((0, k, k))
        # d_stack laid out for the column scaling (row i of block e repeated over the kept
        # column blocks) and for the row scaling (a batched product with blockdiag_e(row i)).
        self.d_columns = np.tile(self.d_stack.transpose(1, 0, 2), (1, 1, r))
        self.minus_sign = np.ones((k, 1, 1))
        self.minus_sign[0] = -1.0  # -S, S = diag(+1 at node 0, -1 elsewhere)
        self.inverse_template = np.zeros((k, 2 * q, 2 * q))
        self.inverse_template[:, :q, :q] = -self.minus_sign * np.eye(q)
        self.inverse_template[:, q:, q:] = np.eye(q)

        # Rows node-major (node, block), columns component-major (block, node).
        constant = np.zeros((k, r, r, k))
        for a in range(q):
            constant[:, a, a, :] = -d_x @ (-self.minus_sign[:, 0] * d_x)
            constant[:, q + a, q + a, :] = -d_lam @ d_lam
        for j in range(2 * q, 2 * q + o):
            constant[:, j, j, :] = d_x
            constant[:, j + o, j + o, :] = d_lam
        self.constant = constant.reshape(k, r, r * k)
        # [blockdiag_e(row i of d_stack[e]); constant rows of node i]: multiplied by the local
        # [-L_YE Lambda | I] it gives the constant part plus the row scaling in one product.
        self.d_rows = np.zeros((k, 2 * q + r, r * k))
        for e in range(2 * q):
            self.d_rows[:, e, e * k : (e + 1) * k] = self.d_stack[e]
        self.d_rows[:, 2 * q :] = self.constant
        node = np.arange(k)[:, None, None]
        rows, cols = np.arange(r)[None, :, None], np.arange(r)[None, None, :]
        self.diagonal_index = ((node * r + rows) * r * k + cols * k + node).ravel()
        # The kernels' view of the same layout: the coupling matrices, the constant diagonal
        # block of each kept component, D_x and D_lam in one stack, and S.
        diagonal_blocks = [constant[:, j, j, :] for j in range(r)]
        self.d_blocks = np.ascontiguousarray(
            np.concatenate([self.d_stack, np.array(diagonal_blocks), [d_x, d_lam]])
        )
        self.s = np.ascontiguousarray(-self.minus_sign[:, 0, 0])
        self.shape = np.array([k, n, q, r], dtype=np.int64)

    def _gather_index(self, row_comp, unk_comp):
        """Where each entry of the permuted local rows comes from, and its sign.

        Local row i of node k (permuted equation order) has the columns
        [kept unknowns (r) | unit columns of the eliminated rows (2q) | unit columns of the kept
        rows (r) | rhs | eliminated unknowns (2q)]. The unit columns make the node-local Schur
        complement carry Lambda and the identity along, which the assembly multiplies with D (see
        :meth:`CondensedSystem.solve`). The source of one iteration is [A~, W, G^, c, d] (flattened)
        followed by the constants [0, 1, x0, g, -F] of :meth:`bind`.
        """
        k, n, r, q = self.k, self.n, self.kept, self.q
        offset_w, offset_g, offset_c = k * n * n, 2 * k * n * n, 3 * k * n * n
        offset_d = offset_c + k * n
        zero = offset_d + k * n
        one, x0, g, minus_f = zero + 1, zero + 2, zero + 2 + n, zero + 2 + 2 * n
        rhs_column = r + 2 * q + r
        width = rhs_column + 1 + 2 * q
        unknown_column = np.concatenate([np.arange(r), rhs_column + 1 + np.arange(2 * q)])
        index = np.full((k, 2 * n, width), zero)
        sign = np.ones((k, 2 * n, width))
        for node in range(k):
            for i, row in enumerate(row_comp):
                ri = row % n
                index[node, i, i if i >= r else r + 2 * q + i] = one  # unit columns
                boundary = (node == 0 and row < n) or (node == k - 1 and row >= n)
                if boundary:
                    # x_0 = x0, or lam_N - F x_N = g: a unit entry on the unknown at the same
                    # position (see the module notes), and -F on the states of node N.
                    index[node, i, unknown_column[i]] = one
                    index[node, i, rhs_column] = (x0 if row < n else g) + unk_comp[i] % n
                    if row >= n:
                        for j, col in enumerate(unk_comp):
                            if col < n:
                                index[node, i, unknown_column[j]] = (
                                    minus_f + (unk_comp[i] % n) * n + col
                                )
                    continue
                index[node, i, rhs_column] = (offset_c if row < n else offset_d) + node * n + ri
                for j, col in enumerate(unk_comp):
                    ci = col % n
                    block = (node * n + ri) * n + ci
                    if row < n and col < n:  # -A~
                        index[node, i, unknown_column[j]] = block
                        sign[node, i, unknown_column[j]] = -1.0
                    elif row < n:  # W
                        index[node, i, unknown_column[j]] = offset_w + block
                    elif col < n:  # G^
                        index[node, i, unknown_column[j]] = offset_g + block
                    else:  # A~^T
                        index[node, i, unknown_column[j]] = (node * n + ci) * n + ri
        return index.reshape(-1), sign.reshape(-1)

    def holds(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the pairs are still kinematic for these Jacobians (A, B)."""
        if not self.q:
            return True
        if _float64_stacks(a, b):
            return bool(condense_kernels.pairs_hold(a, b, self.positions, self._velocities))
        return self._holds_numpy(a, b)

    def _holds_numpy(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The numpy reference of :meth:`holds`."""
        k = a.shape[0]
        rows_a = a.reshape(k, -1)[:, self._a_rows]
        return bool((rows_a == self._unit_rows).all()) and not b[:, self.positions].any()

    @property
    def size(self) -> int:
        """Order of the factored matrix."""
        return self.kept * self.k

    def bind(self, terminal_block, terminal_rhs, x0, use_kernels: bool = True) -> "CondensedSystem":
        """The system of one solve: terminal condition lam_N - F x_N = g and x_0 = x0.

        ``use_kernels`` selects the compiled assembly (default) or the numpy reference.
        """
        constants = np.concatenate(
            [[0.0, 1.0], x0, terminal_rhs, -np.asarray(terminal_block, float).reshape(-1)]
        )
        return CondensedSystem(self, constants, use_kernels)


class CondensedSystem:
    """One solve's condensed system (a :class:`CondensedCollocation` with boundary data).

    Not shared between threads: it owns its work arrays.
    """

    def __init__(
        self, layout: CondensedCollocation, constants: np.ndarray, use_kernels: bool = True
    ):
        self.layout = layout
        self.use_kernels = bool(use_kernels)
        self.pairs = layout.pairs
        self._constants = constants
        k, r, q = layout.k, layout.kept, layout.q
        self._local = np.empty((k, 2 * layout.n, 2 * layout.n + 2 * q + r + 1))

    def solve(self, linear_solver, a_tilde, coupling, g_hat, rhs_x, rhs_lam):
        """New nodal states and costates (K, n), (K, n) of one iteration.

        ``a_tilde``, ``coupling`` (W), ``g_hat`` are (K, n, n); ``rhs_x``, ``rhs_lam`` (K, n) are
        c and d. ``linear_solver`` has a method ``solve(matrix, rhs)``.
        """
        arrays = (a_tilde, coupling, g_hat, rhs_x, rhs_lam)
        if not self.use_kernels:
            return self._solve_numpy(linear_solver, *arrays)
        if not _float64_arrays(arrays):  # the kernels' own output is; other real input converts
            if not all(np.isrealobj(v) for v in arrays):
                return self._solve_numpy(linear_solver, *arrays)
            arrays = tuple(np.asarray(v, dtype=float) for v in arrays)
        lay = self.layout
        gather, sign = lay.gather
        matrix, rhs, right = condense_kernels.assemble(
            *arrays, self._constants, gather, sign, lay.shape, lay.d_blocks, lay.s
        )
        kept = linear_solver.solve(matrix, rhs, overwrite_matrix=True)
        return condense_kernels.back_substitute(kept, right, lay.d_blocks, lay.inverse_unk, lay.n)

    def _solve_numpy(self, linear_solver, a_tilde, coupling, g_hat, rhs_x, rhs_lam):
        """The numpy reference of :meth:`solve` (any dtype)."""
        lay = self.layout
        k, q, r = lay.k, lay.q, lay.kept
        q2 = 2 * q
        source = np.concatenate(
            (a_tilde.reshape(-1), coupling.reshape(-1), g_hat.reshape(-1), rhs_x.reshape(-1),
             rhs_lam.reshape(-1), self._constants)
        )  # fmt: skip
        gather, sign = lay.gather
        local = self._local
        np.multiply(source[gather], sign, out=local.reshape(-1))
        if q == 0:
            matrix = lay.constant.copy()
            matrix.reshape(-1)[lay.diagonal_index] += local[:, :, :r].reshape(-1)
            kept = linear_solver.solve(
                matrix.reshape(r * k, r * k), local[:, :, 2 * r].reshape(-1), overwrite_matrix=True
            )
            return self._unpermute(kept.reshape(r, k).T)

        width = r + q2 + r + 1  # kept unknowns, unit columns, rhs
        l_ye = local[:, :r, width:]
        inverse = lay.inverse_template.copy()
        lam_x = local[:, r + q :, width : width + q] * lay.minus_sign  # -C S
        inverse[:, q:, :q] = lam_x
        # Node by node: Lambda [L_EY | I | 0 | r_E] = [Lambda L_EY | Lambda | 0 | Lambda r_E], and
        # the kept rows minus L_YE times that: [L_YY - L_YE Lambda L_EY | -L_YE Lambda | I | rhs].
        right = inverse @ local[:, r:, :width]
        schur = local[:, :r, :width] - l_ye @ right
        # Constant part and - L_YE Lambda G_EY (D with scaled rows) in one product.
        matrix = schur[:, :, r : r + q2 + r] @ lay.d_rows
        matrix.reshape(-1)[lay.diagonal_index] += schur[:, :, :r].reshape(-1)
        # - G_YE Lambda L_EY: D with scaled columns, into the kept rows of blocks 0..2q-1.
        scaled = right[:, :, :r].transpose(1, 2, 0).reshape(1, q2, r * k)
        matrix[:, :q2] -= lay.d_columns * scaled
        # - G_YE Lambda G_EY for the part of Lambda that varies: D_lam diag(-C S) D_x.
        coupled = lam_x.reshape(k, q * q, 1) * lay.d_x[:, None, :]
        triple = lay.d_lam @ coupled.reshape(k, q * q * k)
        matrix[:, q:q2, : q * k] -= triple.reshape(k, q, q * k)

        local_rhs = right[:, :, width - 1]
        rhs = schur[:, :, width - 1]
        rhs[:, :q2] -= (lay.d_stack @ local_rhs.T[:, :, None])[:, :, 0].T
        kept = linear_solver.solve(
            matrix.reshape(r * k, r * k), rhs.reshape(-1), overwrite_matrix=True
        )
        kept = kept.reshape(r, k).T
        coupled_kept = (lay.d_stack @ kept.T[:q2, :, None])[:, :, 0].T
        stacked = np.concatenate([kept, coupled_kept], axis=1)[:, :, None]
        eliminated = local_rhs - (right[:, :, : r + q2] @ stacked)[:, :, 0]
        return self._unpermute(np.concatenate([kept, eliminated], axis=1))

    def _unpermute(self, values):
        full = values[:, self.layout.inverse_unk]
        return full[:, : self.layout.n], full[:, self.layout.n :]
