r"""Physically consistent least squares: every link's pseudo-inertia positive definite (an LMI).

A rigid body's standard parameters ``theta_i = [m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (``h = m c``
[kg m], ``I_bar`` the rotational inertia about the *joint frame origin* [kg m^2], Pinocchio's
``Inertia.toDynamicParameters`` order) are physically realizable by a mass density iff the 4x4
pseudo-inertia (Wensing, Kim & Slotine, RA-L 2017)

.. math::

    J(\theta_i) = \begin{bmatrix} \Sigma & h \\ h^\top & m \end{bmatrix}, \qquad
    \Sigma = \tfrac12 \operatorname{tr}(\bar I)\, 1_3 - \bar I = \int r r^\top \mathrm{d}m,

is positive semi-definite (``J`` is the body's second-moment matrix of ``[r; 1]``). ``J`` is *linear* in
``theta_i``, so "``J(theta_i) >= eps 1_4`` for every link" is a linear matrix inequality and the
physically consistent fit

.. math::

    \min_{\theta, \phi}\ \tfrac1M \lVert W \theta_{\mathrm{all}} - b \rVert^2
        + \lambda \lVert \theta_{\mathrm{all}} - \theta_{\mathrm{prior}} \rVert^2,
    \qquad \lambda = w \lVert W \rVert_F^2 / (M p)
    \quad \text{s.t.}\quad J(\theta_i) \succeq \varepsilon 1_4\ (i = 1..n_b),\quad \phi \ge 0

(``theta_all = [theta; phi]``, ``phi`` the friction coefficients, ``M`` the number of rows) is a convex
semi-definite programme with a global optimum. It is solved here with cvxpy and the open-source interior
point solver Clarabel (SCS as a fallback).

Why the LMI and not a log-Cholesky parametrization with CasADi/ipopt: the LMI problem is convex, so the
solution is the global optimum, independent of any initial guess, and solvers certify it; the
log-Cholesky form (``J = U U^T`` with ``U`` upper triangular, exponentiated diagonal) is unconstrained but
non-convex in its coordinates, needs a starting point and only finds a local optimum; it cannot represent a
singular ``J`` (``eps = 0``) either. The LMI is also fast here: the data enter only through the
``p x p`` triangular factor ``R`` of ``W = Q R`` (``||W x - b||^2 = ||R x - Q^T b||^2 + const``), so the
conic problem has ``p`` rows whatever the number of samples (measured, whole fit on a loaded 2-core machine:
about 0.15 s for the reacher with 2000 samples, 0.4-0.8 s for the UR5 with 100-2000 samples).

The regularization ``lambda`` picks one realization among the parameter vectors with the same fit (the
standard parameters are not all identifiable); it is tiny by default and can pull toward a prior (e.g. the
URDF's parameters) instead of zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sysid.errors import ModelError

__all__ = ["pseudo_inertia", "pseudo_inertia_eigenvalues", "ConsistentSolution", "solve_consistent",
           "realizability_margin"]


def pseudo_inertia(theta: np.ndarray) -> np.ndarray:
    """Pseudo-inertia ``J`` of each body.

    Args:
        theta: ``(10,)`` or ``(nbodies, 10)`` or ``(10 * nbodies,)`` standard parameters (Pinocchio order).

    Returns:
        ``(nbodies, 4, 4)`` (or ``(4, 4)`` for one ``(10,)`` input) [kg m^2, kg m, kg by block].
    """
    theta = np.asarray(theta, dtype=float)
    single = theta.shape == (10,)
    th = theta.reshape(-1, 10)
    m, h = th[:, 0], th[:, 1:4]
    ixx, ixy, iyy, ixz, iyz, izz = th[:, 4:].T
    ibar = np.stack([np.stack([ixx, ixy, ixz], -1), np.stack([ixy, iyy, iyz], -1),
                     np.stack([ixz, iyz, izz], -1)], -2)
    tr = ixx + iyy + izz
    sigma = 0.5 * tr[:, None, None] * np.eye(3) - ibar
    J = np.zeros((th.shape[0], 4, 4))
    J[:, :3, :3] = sigma
    J[:, :3, 3] = h
    J[:, 3, :3] = h
    J[:, 3, 3] = m
    return J[0] if single else J


def pseudo_inertia_eigenvalues(theta: np.ndarray) -> np.ndarray:
    """``(nbodies, 4)`` ascending eigenvalues of every body's pseudo-inertia (all > 0: physically valid)."""
    return np.linalg.eigvalsh(pseudo_inertia(np.asarray(theta, dtype=float).reshape(-1, 10)))


def _pseudo_inertia_expr(th):  # th: cvxpy expression of shape (10,)
    import cvxpy as cp

    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (th[k] for k in range(10))
    s = 0.5 * (ixx + iyy + izz)
    return cp.bmat([[s - ixx, -ixy, -ixz, hx],
                    [-ixy, s - iyy, -iyz, hy],
                    [-ixz, -iyz, s - izz, hz],
                    [hx, hy, hz, m]])


@dataclass
class ConsistentSolution:
    """Result of :func:`solve_consistent`.

    Attributes:
        theta: ``(10 * nbodies + n_friction,)`` physically consistent standard parameters, then friction.
        status: the solver's status string.
        solver: the solver that produced it.
        objective: the optimal objective value.
        min_eigenvalue: smallest eigenvalue over all pseudo-inertias [kg m^2].
    """

    theta: np.ndarray
    status: str
    solver: str
    objective: float
    min_eigenvalue: float


def solve_consistent(R: np.ndarray, z: np.ndarray, n_rows: int, nbodies: int, friction_nonneg: np.ndarray,
                     prior: np.ndarray | None = None, weight: float = 1e-10, epsilon: float = 1e-8,
                     solver: str = "CLARABEL") -> ConsistentSolution:
    r"""Solve the LMI-constrained least squares of the module docstring.

    Args:
        R: ``(p, p)`` upper-triangular factor of the weighted regressor ``W = Q R`` (full parameter columns:
            ``10 * nbodies`` inertial, then friction).
        z: ``(p,)`` ``Q^T b``.
        n_rows: ``M``, the number of rows of ``W`` (the data term is divided by it).
        nbodies: number of bodies.
        friction_nonneg: ``(p - 10 * nbodies,)`` bool: which friction coefficients must be ``>= 0``.
        prior: ``(p,)`` parameters the regularization pulls toward (default zeros).
        weight: relative weight ``w`` of the regularization: ``lambda = w ||R||_F^2 / (M p)``, i.e. relative to
            the mean squared column norm of ``W / sqrt(M)`` (so it is dimensionless and independent of ``N``).
        epsilon: margin ``eps`` [kg m^2] of ``J >= eps 1``.
        solver: cvxpy solver name (``"CLARABEL"`` or ``"SCS"``).

    Returns:
        A :class:`ConsistentSolution`.

    Raises:
        ModelError: the solver fails or reports an infeasible/unbounded problem.
    """
    import cvxpy as cp

    p = R.shape[1]
    prior = np.zeros(p) if prior is None else np.asarray(prior, dtype=float)
    x = cp.Variable(p)
    scale = 1.0 / np.sqrt(max(n_rows, 1))
    lam = weight * float(np.sum(R ** 2)) / (max(n_rows, 1) * p)  # relative to the mean column power
    objective = cp.sum_squares(scale * R @ x - scale * z) + lam * cp.sum_squares(x - prior)
    cons = [_pseudo_inertia_expr(x[10 * i: 10 * i + 10]) >> epsilon * np.eye(4) for i in range(nbodies)]
    nonneg = np.flatnonzero(np.asarray(friction_nonneg, dtype=bool))
    if nonneg.size:
        cons.append(x[10 * nbodies + nonneg] >= 0)
    prob = cp.Problem(cp.Minimize(objective), cons)
    tried = []
    for name in dict.fromkeys([solver.upper(), "CLARABEL", "SCS"]):
        try:
            prob.solve(solver=name)
        except (cp.error.SolverError, ValueError) as exc:
            tried.append(f"{name}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
            continue
        if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and x.value is not None:
            theta = np.asarray(x.value, dtype=float).copy()
            eig = pseudo_inertia_eigenvalues(theta[: 10 * nbodies]) if nbodies else np.array([np.inf])
            return ConsistentSolution(theta, str(prob.status), name, float(prob.value), float(eig.min()))
        tried.append(f"{name}: status {prob.status}")
    raise ModelError("physically consistent fit failed (" + "; ".join(tried) + ")")


def realizability_margin(projection: np.ndarray, theta_base: np.ndarray, nbodies: int, cap: float = 1.0,
                         solver: str = "CLARABEL") -> float:
    r"""How physically realizable base parameters are: ``max t`` s.t. some full ``x`` has ``P x = theta_b``
    and ``J(x_i) >= t 1_4`` for every body (``t <= cap``).

    A negative margin means *no* physically consistent set of standard parameters reproduces these base
    parameters (so no choice of the unidentifiable parameters can make them physical), which is stronger
    than one realization having a non-positive-definite pseudo-inertia.

    Args:
        projection: ``(r, p)`` the map ``P`` from full to base parameters (``theta_b = P theta``).
        theta_base: ``(r,)``.
        nbodies: number of bodies (the first ``10 nbodies`` columns are inertial; friction is free).
        cap: upper bound on ``t`` [kg m^2] (the margin is unbounded when a body is unconstrained).

    Returns:
        The margin ``t`` [kg m^2].

    Raises:
        ModelError: the solver fails.
    """
    import cvxpy as cp

    x, t = cp.Variable(projection.shape[1]), cp.Variable()
    cons = [projection @ x == theta_base, t <= cap]
    cons += [_pseudo_inertia_expr(x[10 * i: 10 * i + 10]) >> t * np.eye(4) for i in range(nbodies)]
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise ModelError(f"realizability check failed: {exc}") from None
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise ModelError(f"realizability check failed: solver status {prob.status}")
    return float(t.value)
