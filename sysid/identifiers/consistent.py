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
        + \sum_k w_k d_k (\theta_{\mathrm{all},k} - \theta_{\mathrm{prior},k})^2,
    \qquad d_k = \lVert W e_k \rVert^2 / M
    \quad \text{s.t.}\quad J(\theta_i) \succeq \varepsilon 1_4\ (i = 1..n_b),\quad \phi_{\ge} \ge 0,
    \quad \text{bounds}

(``theta_all = [theta; phi]``, ``phi`` the drive coefficients of which friction and rotor inertia must be
``>= 0`` and torque offsets are free, ``M`` the number of rows; ``d_k`` the power of parameter ``k``'s
column, so the weights ``w_k`` are dimensionless) is a convex semi-definite programme with a global optimum.
Optional :class:`Bounds` add linear constraints: a mass range per link, a total-mass range, and a box for
each centre of mass (``m lo <= h <= m hi``). It is solved here with cvxpy and the open-source interior
point solver Clarabel.

**Verified.** A solver's "optimal" is not taken on trust: the returned parameters are checked
(:func:`verify_solution`: every pseudo-inertia eigenvalue ``>= epsilon (1 - VERIFY_RTOL)``, the
nonnegative coefficients ``>= 0``, the bounds). The LMI is imposed with twice the margin so that the
solver's tolerance does not eat the verified one. An inaccurate status (cvxpy's "Solution may be
inaccurate"), a failure or an unverified result is retried with tighter Clarabel settings, then with SCS;
if no attempt is verified the fit raises :class:`~sysid.errors.ModelError` listing every attempt.

Why the LMI and not a log-Cholesky parametrization with CasADi/ipopt: the LMI problem is convex, so the
solution is the global optimum, independent of any initial guess, and solvers certify it; the
log-Cholesky form (``J = U U^T`` with ``U`` upper triangular, exponentiated diagonal) is unconstrained but
non-convex in its coordinates, needs a starting point and only finds a local optimum; it cannot represent a
singular ``J`` (``eps = 0``) either. The LMI is also fast here: the data enter only through the
``p x p`` triangular factor ``R`` of ``W = Q R`` (``||W x - b||^2 = ||R x - Q^T b||^2 + const``), so the
conic problem has ``p`` rows whatever the number of samples (measured, whole fit on a loaded 2-core machine:
about 0.15 s for the reacher with 2000 samples, 0.4-0.8 s for the UR5 with 100-2000 samples).

The regularization picks one realization among the parameter vectors with the same fit (the standard
parameters are not all identifiable): toward the URDF's parameters by default in
:class:`~sysid.identifiers.LinearRegression` (weight 0.1, the rule is in its docstring), toward zero with a
tiny weight without a prior.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sysid.errors import ModelError

__all__ = ["pseudo_inertia", "pseudo_inertia_eigenvalues", "ConsistentSolution", "Bounds", "VERIFY_RTOL",
           "AT_BOUND", "verify_solution", "solve_consistent", "bodies_at_bound", "realizability_margin"]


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
        theta: ``(10 * nbodies + n_drive,)`` physically consistent standard parameters, then drive terms.
        status: the solver's status string.
        solver: the solver (and settings) that produced it.
        objective: the optimal objective value.
        min_eigenvalue: smallest eigenvalue over all pseudo-inertias [kg m^2] (verified ``>= epsilon``).
        attempts: every solve tried, in order, and why a rejected one was rejected.
    """

    theta: np.ndarray
    status: str
    solver: str
    objective: float
    min_eigenvalue: float
    attempts: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Bounds:
    """Optional bounds on the bodies' inertial parameters (all in the joint frames of :attr:`sysid.Robot.parameters`).

    Attributes:
        mass: ``(nbodies, 2)`` ``[lo, hi]`` mass range per body [kg] (``nan``/``inf`` for none), or ``None``.
        total_mass: ``(lo, hi)`` range of the summed body masses [kg], or ``None``.
        com: ``(nbodies, 2, 3)`` ``[lo, hi]`` box of each body's centre of mass [m] (``nan``/``inf`` for none),
            or ``None``; linear in ``theta``: ``m lo <= h <= m hi``.
    """

    mass: np.ndarray | None = None
    total_mass: tuple[float, float] | None = None
    com: np.ndarray | None = None

    @property
    def empty(self) -> bool:
        """True when no bound is set (``mass``, ``total_mass`` and ``com`` all ``None``)."""
        return self.mass is None and self.total_mass is None and self.com is None

    def violations(self, theta: np.ndarray, names: list[str], rtol: float = 0.0) -> list[str]:
        """What ``theta`` ``(10 nbodies,)`` breaks, one phrase per broken bound (``rtol``: relative slack)."""
        th = np.asarray(theta, dtype=float).reshape(-1, 10)
        m, h = th[:, 0], th[:, 1:4]
        out = []
        if self.mass is not None:
            for i, (lo, hi) in enumerate(np.asarray(self.mass, dtype=float)):
                slack = rtol * max(abs(m[i]), 1e-12)
                if (np.isfinite(lo) and m[i] < lo - slack) or (np.isfinite(hi) and m[i] > hi + slack):
                    out.append(f"{names[i]}: mass {m[i]:.4g} kg outside [{lo:g}, {hi:g}]")
        if self.total_mass is not None:
            lo, hi = self.total_mass
            tot = float(m.sum())
            slack = rtol * max(abs(tot), 1e-12)
            if (np.isfinite(lo) and tot < lo - slack) or (np.isfinite(hi) and tot > hi + slack):
                out.append(f"total mass {tot:.4g} kg outside [{lo:g}, {hi:g}]")
        if self.com is not None:
            box = np.asarray(self.com, dtype=float)
            for i in range(th.shape[0]):
                c = h[i] / m[i] if m[i] > 0 else np.full(3, np.nan)
                lo, hi = box[i, 0], box[i, 1]
                slack = rtol * np.maximum(np.abs(c), 1e-3)
                bad = (np.isfinite(lo) & ~(c >= lo - slack)) | (np.isfinite(hi) & ~(c <= hi + slack))
                if bad.any():
                    out.append(f"{names[i]}: centre of mass {np.round(c, 4).tolist()} m outside the box "
                               f"{lo.tolist()}..{hi.tolist()}")
        return out

    def constraints(self, x, nbodies: int) -> list:
        """Cvxpy constraints on the variable ``x`` (inertial part first)."""
        cons = []
        m = [x[10 * i] for i in range(nbodies)]
        if self.mass is not None:
            for i, (lo, hi) in enumerate(np.asarray(self.mass, dtype=float)):
                if np.isfinite(lo):
                    cons.append(m[i] >= lo)
                if np.isfinite(hi):
                    cons.append(m[i] <= hi)
        if self.total_mass is not None:
            lo, hi = self.total_mass
            total = sum(m)
            if np.isfinite(lo):
                cons.append(total >= lo)
            if np.isfinite(hi):
                cons.append(total <= hi)
        if self.com is not None:
            box = np.asarray(self.com, dtype=float)
            for i in range(nbodies):
                for a in range(3):
                    lo, hi = box[i, 0, a], box[i, 1, a]
                    if np.isfinite(lo):
                        cons.append(x[10 * i + 1 + a] >= lo * m[i])
                    if np.isfinite(hi):
                        cons.append(x[10 * i + 1 + a] <= hi * m[i])
        return cons


#: the verification's tolerance on ``J >= epsilon 1``: ``eig >= epsilon (1 - VERIFY_RTOL)``.
VERIFY_RTOL = 1e-3
#: the solves tried in order: (solver, settings); the requested solver's defaults go first.
_RETRIES = (("CLARABEL", {}),
            ("CLARABEL", {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "max_iter": 500}),
            ("SCS", {"eps": 1e-9, "max_iters": 200000}))


def _solve_once(problem, x, solver: str, settings: dict) -> tuple[str, np.ndarray | None, list[str]]:
    """One cvxpy solve: ``(status, x.value, warnings)`` (the solver's warnings are returned, not printed)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem.solve(solver=solver, **settings)
    return str(problem.status), None if x.value is None else np.array(x.value, dtype=float), \
        [str(w.message).splitlines()[0] for w in caught]


def verify_solution(theta: np.ndarray, nbodies: int, epsilon: float, nonneg: np.ndarray,
                    bounds: Bounds | None = None, names: list[str] | None = None) -> list[str]:
    """What a candidate solution of :func:`solve_consistent` breaks (empty: verified).

    Checks every pseudo-inertia eigenvalue ``>= epsilon (1 - VERIFY_RTOL)``, the nonnegative coefficients
    ``>= 0`` and the bounds (relative slack ``1e-6``).
    """
    names = names or [f"body {i}" for i in range(nbodies)]
    theta = np.asarray(theta, dtype=float)
    if not np.all(np.isfinite(theta)):
        return ["non-finite parameters"]
    out = []
    if nbodies:
        eig = pseudo_inertia_eigenvalues(theta[: 10 * nbodies]).min(axis=1)
        for i in np.flatnonzero(eig < epsilon * (1 - VERIFY_RTOL)):
            out.append(f"{names[i]}: pseudo-inertia eigenvalue {eig[i]:.3g} < margin {epsilon:g}")
    neg = np.flatnonzero(theta[10 * nbodies + nonneg] < 0) if nonneg.size else []
    if len(neg):
        out.append(f"{len(neg)} coefficient(s) that must be >= 0 are negative")
    if bounds is not None and not bounds.empty:
        out += bounds.violations(theta[: 10 * nbodies], names, rtol=1e-6)
    return out


def solve_consistent(R: np.ndarray, z: np.ndarray, n_rows: int, nbodies: int, friction_nonneg: np.ndarray,
                     prior: np.ndarray | None = None, weight: float | np.ndarray = 1e-10, epsilon: float = 1e-8,
                     solver: str = "CLARABEL", bounds: Bounds | None = None,
                     body_names: list[str] | None = None) -> ConsistentSolution:
    r"""Solve the LMI-constrained least squares of the module docstring, and verify the result.

    The regularization is scaled per parameter by its column's power, ``lambda_k = w_k d_k``,
    ``d_k = ||W e_k||^2 / M`` (floored at ``1e-6`` of the mean): moving parameter ``k`` by ``delta`` from the
    prior costs ``w_k`` times the mean squared torque that ``delta`` alone would produce, so ``w`` is
    dimensionless and means the same for a link mass, an inertia and a rotor inertia.

    The LMI is imposed with twice the margin (``J >= 2 epsilon 1``) so that the solver's own tolerance
    leaves the verified ``J >= epsilon 1`` intact; tiny negative values of the nonnegative coefficients
    (above ``-1e-9`` of their scale) are set to 0. Every solution is verified (:func:`verify_solution`); an
    inaccurate, failed or unverified solve is retried with tighter settings and another solver
    (``_RETRIES``), and if none is verified the fit is a :class:`ModelError`.

    Args:
        R: ``(p, p)`` upper-triangular factor of the weighted regressor ``W = Q R`` (full parameter columns:
            ``10 * nbodies`` inertial, then the drive terms).
        z: ``(p,)`` ``Q^T b``.
        n_rows: ``M``, the number of rows of ``W`` (the data term is divided by it).
        nbodies: number of bodies.
        friction_nonneg: ``(p - 10 * nbodies,)`` bool: which drive coefficients must be ``>= 0``.
        prior: ``(p,)`` parameters the regularization pulls toward (default zeros).
        weight: ``w`` (scalar or ``(p,)``), relative weight of the regularization (see above).
        epsilon: margin ``eps`` [kg m^2] of ``J >= eps 1``.
        solver: the cvxpy solver tried first (``"CLARABEL"`` or ``"SCS"``).
        bounds: optional :class:`Bounds`.
        body_names: the bodies' names for messages.

    Returns:
        A verified :class:`ConsistentSolution`.

    Raises:
        ModelError: a weight <= 0, the bounds make the problem infeasible, or no solve is verified.
    """
    import cvxpy as cp

    p = R.shape[1]
    names = body_names or [f"body {i}" for i in range(nbodies)]
    prior = np.zeros(p) if prior is None else np.asarray(prior, dtype=float)
    w = np.broadcast_to(np.asarray(weight, dtype=float), (p,))
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ModelError(f"the prior weight must be > 0, got {np.unique(w).tolist()}")
    m = max(n_rows, 1)
    d = np.sum(R ** 2, axis=0) / m
    lam = w * np.maximum(d, 1e-6 * max(float(d.mean()), np.finfo(float).tiny))
    x = cp.Variable(p)
    objective = cp.sum_squares(R @ x - z) / m + cp.sum_squares(cp.multiply(np.sqrt(lam), x - prior))
    cons = [_pseudo_inertia_expr(x[10 * i: 10 * i + 10]) >> 2 * epsilon * np.eye(4) for i in range(nbodies)]
    nonneg = np.flatnonzero(np.asarray(friction_nonneg, dtype=bool))
    if nonneg.size:
        cons.append(x[10 * nbodies + nonneg] >= 0)
    if bounds is not None and not bounds.empty:
        cons += bounds.constraints(x, nbodies)
    prob = cp.Problem(cp.Minimize(objective), cons)
    tried: list[str] = []
    order = [(solver.upper(), {})] + [r for r in _RETRIES if r != (solver.upper(), {})]
    infeasible = 0
    for name, settings in order:
        label = name + (" (tight)" if settings else "")
        try:
            status, value, warns = _solve_once(prob, x, name, settings)
        except (cp.error.SolverError, ValueError) as exc:
            tried.append(f"{label}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
            continue
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            infeasible += 1
        if status != cp.OPTIMAL or value is None:
            tried.append(f"{label}: status {status}" + (f" ({warns[0]})" if warns else ""))
            continue
        theta = value.copy()
        if nonneg.size:
            idx = 10 * nbodies + nonneg
            scale = max(1.0, float(np.abs(theta[idx]).max()))
            theta[idx] = np.where((theta[idx] < 0) & (theta[idx] > -1e-9 * scale), 0.0, theta[idx])
        problems = verify_solution(theta, nbodies, epsilon, nonneg, bounds, names)
        if problems:
            tried.append(f"{label}: not verified ({'; '.join(problems[:3])})")
            continue
        eig = pseudo_inertia_eigenvalues(theta[: 10 * nbodies]) if nbodies else np.array([np.inf])
        return ConsistentSolution(theta, status, label, float(prob.value), float(eig.min()), tried + [f"{label}: ok"])
    if bounds is not None and not bounds.empty and infeasible:
        raise ModelError("the bounds make the physically consistent fit infeasible (no parameters satisfy them "
                         "and J >= epsilon together; " + "; ".join(tried) + ")")
    raise ModelError("physically consistent fit failed: no verified solution (" + "; ".join(tried) + ")")


#: a body whose smallest pseudo-inertia eigenvalue is at most ``AT_BOUND * epsilon`` is *at the bound*: the LMI is
#: active there (the solve imposes ``2 epsilon``, so a body the data push against the constraint ends near
#: ``2 epsilon``, while a physical body's smallest eigenvalue is orders of magnitude larger)
AT_BOUND = 10.0


def bodies_at_bound(theta: np.ndarray, nbodies: int, epsilon: float, factor: float = AT_BOUND) -> np.ndarray:
    r"""Indices of the bodies whose pseudo-inertia the consistency constraint holds at its bound.

    ``lambda_min(J(theta_i)) <= factor * max(epsilon, 1e-12)``. At the bound the least-squares optimum lies outside
    the physically consistent set along that body: the data ask for a mass distribution no body has (a negative
    second moment), and the constraint, not the data, decides the body's smallest principal second moment ``~0``
    (a flat body; a rod or a point mass when two or three of them end there). A rigid-body-plus-drive model that
    explains the data does not end there; unmodelled effects (another friction law, a wrong transmission, a delay
    between signals) are the usual cause.

    Args:
        theta: ``(10 * nbodies + ...,)`` standard parameters (the drive terms after them are ignored).
        nbodies: number of bodies.
        epsilon: the fit's ``epsilon`` [kg m^2].
        factor: the multiple of ``epsilon`` counted as the bound.

    Returns:
        ``(k,)`` ascending body indices.
    """
    lam = pseudo_inertia_eigenvalues(np.asarray(theta, dtype=float)[: 10 * nbodies])[:, 0]
    return np.flatnonzero(lam <= factor * max(float(epsilon), 1e-12))


def realizability_margin(projection: np.ndarray, theta_base: np.ndarray, nbodies: int, cap: float = 1.0,
                         solver: str = "CLARABEL") -> float:
    r"""How physically realizable base parameters are: the largest pseudo-inertia margin ``t`` they allow.

    ``max t`` s.t. some full ``x`` has ``P x = theta_b`` and ``J(x_i) >= t 1_4`` for every body (``t <= cap``).

    A negative margin means *no* physically consistent set of standard parameters reproduces these base
    parameters (so no choice of the unidentifiable parameters can make them physical), which is stronger
    than one realization having a non-positive-definite pseudo-inertia.

    Args:
        projection: ``(r, p)`` the map ``P`` from full to base parameters (``theta_b = P theta``).
        theta_base: ``(r,)``.
        nbodies: number of bodies (the first ``10 nbodies`` columns are inertial; friction is free).
        cap: upper bound on ``t`` [kg m^2] (the margin is unbounded when a body is unconstrained).
        solver: the cvxpy solver's name (default ``"CLARABEL"``).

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
