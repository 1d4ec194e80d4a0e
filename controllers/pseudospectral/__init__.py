"""Pseudospectral optimal control: JGL nodes, differentiation and quadrature, and the
quasi-linearization / Newton solver of Williams' receding-horizon method."""

from controllers.pseudospectral.nodes import (
    barycentric_weights,
    differentiation_matrix,
    interpolate,
    interpolation_matrix,
    jgl_nodes,
    quadrature_weights,
)
from controllers.pseudospectral.problem import OptimalControlProblem
from controllers.pseudospectral.result import STATUS_MESSAGES, OCPResult
from controllers.pseudospectral.solver import solve_ocp

__all__ = [
    "OCPResult",
    "OptimalControlProblem",
    "STATUS_MESSAGES",
    "barycentric_weights",
    "differentiation_matrix",
    "interpolate",
    "interpolation_matrix",
    "jgl_nodes",
    "quadrature_weights",
    "solve_ocp",
]
