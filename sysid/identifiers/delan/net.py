"""The Deep Lagrangian Network as a :class:`torch.nn.Module`, with analytic derivatives in the forward pass.

Structure (Lutter et al., ICLR 2019; paper sections 3.2-3.2.4)::

    x = phi(q)                     input features: (cos q_i, sin q_i) for revolute joints, (q_i - m_i) / s_i else;
                                   none for a coordinate named ``invariant`` (cyclic: dx/dq_i = 0)
    h = sigma(W_k ... sigma(W_1 x))   shared trunk
    z = W_L h + b_L                           one head entry per element of L (row-major, n^2)
    L_ii = softplus(z_ii) + offset            diagonal of L
    L_ij = z_ij (i > j),  L_ij = 0 (i < j)    strictly lower part of L (the upper entries are masked)
    g = W_g h + b_g            or   g = dV/dq with V = w_V h + b_V     (n,)
    H = L L^T                                 positive definite because diag(L) >= offset > 0

(the diagonal, lower and g heads share one ``nn.Linear`` for speed; each part is initialized as a layer of
its own).

The Euler-Lagrange terms::

    Ldot = sum_k dL/dq_k qd_k,   Hdot = Ldot L^T + L Ldot^T
    d(qd^T H qd)/dq_k = 2 (L^T qd) . (dL/dq_k^T qd) = 2 dT/dq_k,   T = 1/2 |L^T qd|^2
    c = Hdot qd - 1/2 d(qd^T H qd)/dq
    tau = H qdd + c + g
    dE/dt = qd^T (H qdd + 1/2 Hdot qd + g)            (= qd^T tau identically)
    qdd = H^-1 (B u - c - g)                           (forward model, via the Cholesky factor L)

come from the network in closed form, by one of two paths (:meth:`LagrangianNet.forward`'s ``method``):

* the full Jacobian: every layer also propagates the Jacobian of its output with respect to ``q``
  (``J_{k+1} = sigma'(z_k) W_k J_k``, batched, :mod:`sysid.identifiers.delan.jacobian_mlp`), so ``dL/dq`` is known and
  the terms follow (:mod:`sysid.identifiers.delan.euler_lagrange`); ``n + 1`` rows per sample through trunk and head;
* the tangent path: ``Ldot`` from one tangent row along ``qd`` and ``dT/dq`` from one reverse pass
  (:mod:`sysid.identifiers.delan.tangent`), without ``dL/dq``; its cost barely grows with ``n``.

The default takes the first up to ``LagrangianNet.JACOBIAN_MAX_N`` coordinates (fewer kernels at equal
arithmetic), the second above; :meth:`LagrangianNet.lower` (and ``dL``) always takes the first.

Shapes: ``q``, ``qd``, ``qdd`` are ``(N, n)``; ``L``, ``H`` are ``(N, n, n)``; ``dL/dq`` is ``(n, N, n, n)``
with the derivative index first (``dL[k] = dL/dq_k``). There is no double backward: on both paths the
second-derivative terms reach the parameters' gradients through reverse passes written out by hand, run as one
or two autograd nodes per call, and checked against plain autograd (``tests/test_delan_net_grads.py``). Why: a
training step launches far fewer kernels than under autograd and takes less time (figures:
``benchmarks/results/delan_defaults.md``, ``benchmarks/results/tx40_networks.md``;
``benchmarks/bench_training_speed.py`` prints the current cost against the feed-forward net). The price:
gradients are first order only (no double backward, no ``torch.func`` transforms through the net), ``qd`` and
``qdd`` are data (no gradients with respect to them), and the sample-major outputs are views of component-major
tensors (read them; do not modify them in place).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from sysid.identifiers.delan.euler_lagrange import cholesky_rows, el_backward, el_forward
from sysid.identifiers.delan.jacobian_mlp import ACTIVATIONS, mlp_backward, mlp_forward, mlp_parameters, stack_rows
from sysid.identifiers.delan.tangent import tangent_terms

__all__ = ["LagrangianNet", "ACTIVATIONS", "cholesky_solve", "spd_solve"]


class LagrangianNet(nn.Module):
    """``L(q)`` and ``g(q)`` networks with analytic ``dL/dq``; the Euler-Lagrange terms from them.

    Args:
        n: number of generalized coordinates (``nq == nv``).
        revolute: ``(n,)`` flags; revolute coordinates are fed as ``(cos q, sin q)`` when ``angle_features``.
        hidden: widths of the shared hidden layers, e.g. ``(64, 64)``.
        activation: a key of :data:`ACTIVATIONS`.
        diag_offset: ``b > 0`` added to ``softplus`` on the diagonal of ``L``; ``L`` is invertible, so ``H = L L^T``
            is positive definite (``det H >= b^(2n)``; ``lambda_min`` is not bounded by ``b^2``).
        potential: learn a potential ``V(q)`` and take ``g = dV/dq`` instead of a ``g`` head.
        angle_features: feed revolute coordinates as ``(cos, sin)``.
        init: ``"xavier_normal"``, ``"xavier_uniform"``, ``"orthogonal"`` or ``"kaiming"`` for the weights
            (biases zero).
        init_gain: gain of the weight initialization.
        diag_bias: initial bias of the diagonal head (``softplus(diag_bias) + offset`` is the initial ``L_ii``).
        invariant: indices of coordinates the dynamics does not depend on (cyclic coordinates, e.g.
            :func:`sysid.robot.invariant_coordinates`): they get no input feature, so ``dx/dq_k = 0`` for them and
            ``L``, ``g`` (and ``H``, ``c``, ``V``) are exactly independent of them; the input has fewer columns.
        feature_scale: ``(n,)`` gains ``beta_k > 0`` of each coordinate's input features, ``x_k -> beta_k x_k``
            (``None``: all 1). A gain below 1 starts the network less sensitive to that coordinate and makes it
            take more Adam steps to grow one: a prior for a joint the dynamics depends on weakly (the last wrist
            joint, which turns only the hand about its own axis). The represented functions are the same.
    """

    #: :meth:`forward` takes the full Jacobian path up to this many coordinates, the tangent path above
    JACOBIAN_MAX_N = 3

    def __init__(self, n: int, revolute: Sequence[bool], hidden: Sequence[int] = (64, 64),
                 activation: str = "tanh", diag_offset: float = 1e-3, potential: bool = False,
                 angle_features: bool = True, init: str = "xavier_normal", init_gain: float = 1.0,
                 diag_bias: float = 0.0, invariant: Sequence[int] = (),
                 feature_scale: Sequence[float] | None = None):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose from {sorted(ACTIVATIONS)}")
        self.n = int(n)
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.diag_offset = float(diag_offset)
        self.potential = bool(potential)
        rev = torch.tensor([bool(r) and angle_features for r in revolute], dtype=torch.bool)
        removed = sorted({int(k) for k in invariant})
        if any(not 0 <= k < n for k in removed):
            raise ValueError(f"invariant coordinates {removed} out of range for {n} coordinates")
        if len(removed) == n:
            raise ValueError(f"invariant coordinates {removed}: every coordinate removed, the network has no input")
        keep = torch.tensor([k for k in range(n) if k not in removed], dtype=torch.long)
        self.invariant = tuple(removed)
        self._removed = bool(removed)
        self.register_buffer("revolute", rev, persistent=False)
        self.register_buffer("keep_index", keep, persistent=False)                 # coordinates with features
        self.register_buffer("keep_revolute", rev[keep], persistent=False)
        kept_rev = keep[rev[keep]]
        self.register_buffer("rev_index", kept_rev, persistent=False)               # kept angles (their sines)
        self._all_angles = bool(rev.all()) and not removed
        m = len(keep)
        self._angles_only = bool(rev[keep].all())
        # kept coordinates all angles: [x; dx/dq_0; ...] = x @ maps[b] with x = (cos q_K, sin q_K); maps[0] = I
        # and maps[1 + k] sends (cos q_k, sin q_k) to (-sin q_k, cos q_k) in the same columns, zeroing the others
        # (all zero for a removed k)
        maps = torch.zeros(n + 1, 2 * m, 2 * m)
        maps[0] = torch.eye(2 * m)
        for p, k in enumerate(keep.tolist()):
            maps[1 + k, m + p, p], maps[1 + k, p, m + p] = -1.0, 1.0
        self.register_buffer("angle_maps", maps, persistent=False)
        # feature_coord[i]: the coordinate input feature i depends on (features: the kept firsts, then sines)
        coord = torch.cat([keep, kept_rev])
        self.register_buffer("feature_coord", coord, persistent=False)
        # feature_of[k, i] = 1 if input feature i depends on coordinate k (a removed k: a zero row)
        feature_of = (torch.arange(n)[:, None] == coord[None, :]).to(torch.get_default_dtype())
        self.register_buffer("feature_of", feature_of, persistent=False)
        # feature_scale[k] multiplies coordinate k's features (and their derivatives): a weaker input (< 1)
        # starts the network less sensitive to that coordinate (data, from the config: not in the weights)
        gain = torch.ones(n) if feature_scale is None else torch.as_tensor([float(x) for x in feature_scale])
        if gain.shape != (n,) or not bool(torch.all(torch.isfinite(gain) & (gain > 0))):
            raise ValueError(f"feature_scale must be {n} finite numbers > 0 (one per joint), got {list(gain.tolist())}")
        self._gained = bool(torch.any(gain != 1.0))
        self.register_buffer("feature_gain", gain[coord].to(torch.get_default_dtype()), persistent=False)
        self.register_buffer("q_mean", torch.zeros(n))
        self.register_buffer("q_std", torch.ones(n))
        n_in = int(coord.numel())
        widths = [n_in, *[int(h) for h in hidden]]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        nn_ = n * n
        # one linear head: [L in row-major order (n^2; the upper triangle is masked out) | g (n) or V (1)]
        self.head = nn.Linear(widths[-1], nn_ + (1 if potential else n))
        diag = torch.zeros(nn_, dtype=torch.bool)
        diag[torch.arange(n) * (n + 1)] = True
        self.register_buffer("diag_mask", diag, persistent=False)
        self.register_buffer("lower_mask", torch.ones(n, n).tril(-1).flatten(), persistent=False)
        self._init(init, init_gain, diag_bias)

    def _init(self, init: str, gain: float, diag_bias: float) -> None:
        fns = {"xavier_normal": lambda w: nn.init.xavier_normal_(w, gain),
               "xavier_uniform": lambda w: nn.init.xavier_uniform_(w, gain),
               "orthogonal": lambda w: nn.init.orthogonal_(w, gain),
               "kaiming": lambda w: nn.init.kaiming_normal_(w, nonlinearity="relu")}
        if init not in fns:
            raise ValueError(f"unknown init {init!r}; choose from {sorted(fns)}")
        nn_ = self.n * self.n
        diag, lower = self.diag_mask, self.lower_mask.bool()
        with torch.no_grad():
            for lin in self.layers:
                fns[init](lin.weight)
            W = self.head.weight
            W.zero_()
            # each part of the head (diagonal, lower triangle, g) initialized as a layer of its own
            for rows in (diag.nonzero().flatten(), lower.nonzero().flatten(), torch.arange(nn_, W.shape[0])):
                if rows.numel():
                    W[rows] = fns[init](torch.empty(rows.numel(), W.shape[1]))
            for lin in [*self.layers, self.head]:
                lin.bias.zero_()
            self.head.bias[:nn_][diag] = diag_bias

    # ------------------------------------------------------------------ pieces
    def _kept(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(q_K, revolute_K, mean_K, std_K)`` of the coordinates ``K`` that have features.

        ``K`` is every coordinate unless some are ``invariant``.
        """
        if not self._removed:
            return q, self.revolute, self.q_mean, self.q_std
        k = self.keep_index
        return q.index_select(1, k), self.keep_revolute, self.q_mean.index_select(0, k), self.q_std.index_select(0, k)

    def inputs(self, q: torch.Tensor) -> torch.Tensor:
        """Input features ``x = phi(q)`` ``(N, d)``: ``(cos q_i | (q_i - mean_i) / std_i, then sin q_i)``.

        The cosine for an angle fed as (cos, sin), the standardized coordinate otherwise; the sines of the angles
        follow. An invariant coordinate has no feature.
        """
        qk, rev, mean, std = self._kept(q)
        x = torch.cat([torch.where(rev, torch.cos(qk), (qk - mean) / std),
                       torch.sin(q.index_select(1, self.rev_index))], dim=1)
        return x * self.feature_gain if self._gained else x

    def feature_derivatives(self, q: torch.Tensor) -> torch.Tensor:
        """``dfeat`` ``(N, d)``: ``dfeat[:, f] = dx_f / dq_c(f)`` (feature ``f`` depends on coordinate ``c(f)``)."""
        qk, rev, _, std = self._kept(q)
        d = torch.cat([torch.where(rev, -torch.sin(qk), 1.0 / std),
                       torch.cos(q.index_select(1, self.rev_index))], dim=1)
        return d * self.feature_gain if self._gained else d

    def features(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Input features ``x = phi(q)`` ``(N, d)`` and their Jacobian, derivative first: ``(n, N, d)``."""
        dfeat = self.feature_derivatives(q)
        return self.inputs(q), self.feature_of.unsqueeze(1) * dfeat     # feature_of: (n, d) 0/1 mask

    def stacked_features(self, q: torch.Tensor) -> torch.Tensor:
        """``S0 = [x; dx/dq_0; ...; dx/dq_{n-1}]`` ``((n+1) N, d)``, the input rows of the Jacobian MLP."""
        if self._angles_only:                                            # one batched product over the kept angles
            qk = self._kept(q)[0]
            x = torch.cat([torch.cos(qk), torch.sin(qk)], 1)
            if self._gained:        # a joint's (cos, sin) and their derivative (-sin, cos) share its gain
                x = x * self.feature_gain
            return torch.matmul(x, self.angle_maps).view(-1, x.shape[1])
        return stack_rows(*self.features(q))

    def trunk(self, q: torch.Tensor) -> torch.Tensor:
        """Last hidden layer ``h`` ``(N, w)``, without its Jacobian.

        Only the training path's :func:`~sysid.identifiers.delan.jacobian_mlp.mlp_forward` carries the Jacobian.
        """
        h = self.inputs(q)
        for lin in self.layers:
            h = self._act(lin(h))[0]
        return h

    def lower(self, q: torch.Tensor, need_grad: bool = True) -> dict[str, torch.Tensor]:
        """``L`` ``(N, n, n)`` and ``g`` ``(N, n)``, with ``dL`` and ``V`` when asked.

        With ``need_grad`` (always with ``potential``) ``dL`` ``(n, N, n, n)`` (``dL[k] = dL/dq_k``); with ``potential``
        ``V`` ``(N,)``. With ``dL`` these are views of the component-major terms (not copies; do not modify them in
        place).

        ``L_ii = softplus(z_ii) + offset``, ``L_ij = z_ij`` for ``i > j``, ``0`` above the diagonal, from the
        head's outputs ``z``; ``g`` from its own outputs, or ``g = dV/dq`` with ``potential``.
        """
        if need_grad or self.potential:
            return self._dynamics(q)[0]
        N, n, k = q.shape[0], self.n, self.n * self.n
        y = self.head(self.trunk(q)).t()                                             # (m, N)
        L = cholesky_rows(y[:k], self.diag_mask[:, None], self.lower_mask[:, None], self.diag_offset)
        return {"L": L.view(n, n, N).permute(2, 0, 1), "g": y[k:].t()}

    def _dynamics(self, q: torch.Tensor, v: torch.Tensor | None = None, w: torch.Tensor | None = None,
                  need_cg: bool = False):
        """The network and the Euler-Lagrange terms at ``q`` ``(N, n)`` and component-major ``v``, ``w`` ``(n, N)``.

        They are computed as one autograd node (:class:`_Lagrangian`): the sample-major dict of :meth:`lower`, and
        ``a``, ``cg``, ``tau`` ``(n, N)`` (``None`` if not asked).
        """
        L, dL, g, a, cg, tau, V = _Lagrangian.apply(
            self.stacked_features(q), q.shape[0], v, w, self.lower_mask[:, None],
            self.diag_offset, self.potential, need_cg, self.activation, *mlp_parameters(self.layers, self.head))
        terms = {"L": L.permute(2, 0, 1), "dL": dL.permute(2, 3, 0, 1), "g": g.t()}
        if self.potential:
            terms["V"] = V
        return terms, a, cg, tau

    # ------------------------------------------------------------------ dynamics
    def forward(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor | None = None,
                tau_in: torch.Tensor | None = None, power: bool = False,
                method: str | None = None, row_scale: torch.Tensor | None = None,
                g_scale: torch.Tensor | None = None, need_c: bool = False) -> dict[str, torch.Tensor]:
        """The Euler-Lagrange terms at ``(q, qd)``.

        With ``Ldot = sum_k (dL/dq_k) qd_k`` and ``a = L^T qd``::

            1/2 d(qd^T H qd)/dq_k = qd^T (dL/dq_k) a  = dT/dq_k,   T = 1/2 |a|^2
            c = Hdot qd - 1/2 d(qd^T H qd)/dq = Ldot a + L Ldot^T qd - dT/dq
            tau = L (L^T qdd + Ldot^T qd) + Ldot a - dT/dq + g
            dE/dt = qd^T (H qdd + 1/2 Hdot qd + g) = qd^T tau

        Two ways to the same values (``qd`` and ``qdd`` are data: they must not require gradients):

        * ``"tangent"``: ``Ldot`` from one tangent row pushed forward along ``qd`` and ``dT/dq`` from one
          reverse pass (:mod:`sysid.identifiers.delan.tangent`); ``dL/dq`` is not formed (the result's
          ``dL`` is computed on first access). Its cost barely grows with ``n``.
        * ``"jacobian"``: the full Jacobian ``dL/dq`` through the trunk and head
          (:func:`~sysid.identifiers.delan.euler_lagrange.el_forward`, one autograd node with the network),
          ``(n + 1)`` rows per sample and ``n^2 (n + 1)`` head outputs: fewer operations at small ``n``.
        * ``None`` (default): ``"jacobian"`` for ``n <= JACOBIAN_MAX_N``, else ``"tangent"`` (the measured
          crossover, ``benchmarks/results/tx40_networks.md``).

        Args:
            q: ``(N, n)`` positions [rad or m].
            qd: ``(N, n)`` velocities.
            qdd: ``(N, n)`` accelerations; gives ``tau`` [N m or N] (and ``power`` [W] if asked).
            tau_in: ``(N, n)`` applied generalized forces ``B u``; gives the forward model ``qdd_fwd``.
            power: also return ``power = dE/dt`` ``(N,)`` (needs ``qdd``).
            method: ``"tangent"``, ``"jacobian"`` or ``None`` (by ``n``; see above).
            row_scale: ``(n,)`` positive scales ``s`` of ``L``'s rows (``L = diag(s) L~``, so ``H = S H~ S``), or
                ``None``; differentiable. Tangent path only (a ``ValueError`` else).
            g_scale: ``(n,)`` scales of ``g`` (``g = diag(s_g) g~``), with ``row_scale``; with a potential ``(1,)``
                (``V = s_g V~``).
            need_c: also return ``c`` with ``qdd`` and no ``tau_in`` (for a caller that inverts an ``H`` of its
                own, :meth:`~sysid.identifiers.delan.model.DeLaNModule.terms`).

        Returns:
            dict with ``L`` ``(N, n, n)``, ``dL`` ``(n, N, n, n)``, ``g`` ``(N, n)``, ``a = L^T qd``, and
            ``c`` (when ``qdd`` is not given, with ``tau_in`` or ``need_c``), ``tau``, ``power``, ``qdd_fwd`` as asked
            (and ``V`` ``(N,)`` with a potential). On the tangent path ``dL`` is computed when first read as
            ``out["dL"]`` (by :meth:`lower`); until then it is not among the dict's keys (``out.get("dL")`` is
            ``None``).
        """
        if torch.is_grad_enabled() and (qd.requires_grad or (qdd is not None and qdd.requires_grad)):
            raise ValueError("LagrangianNet: qd / qdd are data; gradients with respect to them are not "
                             "implemented (pass detached tensors)")
        if method is None:
            method = "jacobian" if self.n <= self.JACOBIAN_MAX_N else "tangent"
        scaled = row_scale is not None or g_scale is not None
        if scaled and method != "tangent":
            raise ValueError("LagrangianNet: row_scale / g_scale need the tangent path")
        if method == "jacobian":
            return self._forward_jacobian(q, qd, qdd, tau_in, power, need_c)
        if method != "tangent":
            raise ValueError(f"unknown method {method!r}; choose 'tangent', 'jacobian' or None")
        S0, dfeat = self.tangent_rows(q, qd)
        need_cg = qdd is None or tau_in is not None or need_c
        coord = None if self._all_angles else self.feature_coord                # None: paired (cos, sin)
        t = tangent_terms(S0, dfeat, coord, qd, qdd, mlp_parameters(self.layers, self.head), self.activation,
                          self.lower_mask[:, None], self.diag_offset, self.potential,
                          need_cg, row_scale, g_scale)
        out = _Terms(self, q, {"L": t["L"], "g": t["g"]}, row_scale)
        if self.potential:
            out["V"] = t["V"]
        out["a"] = t["a"]
        if need_cg:
            out["c"] = t["cg"] - t["g"]
            if tau_in is not None:
                out["qdd_fwd"] = cholesky_solve(t["L"], tau_in - t["cg"])
        if qdd is not None:
            out["tau"] = t["tau"]
            if power:
                out["power"] = (qd * t["tau"]).sum(-1)                               # dE/dt = qd^T tau
        return out

    def tangent_rows(self, q: torch.Tensor, qd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``S0 = [x; xdot]`` ``(2 N, d)`` and ``dfeat`` ``(N, d)``: the tangent path's input rows.

        ``x = phi(q)``, ``xdot = phi'(q) qd`` and ``dfeat[:, f] = dx_f / dq_c(f)`` (feature ``f`` depends on
        coordinate ``c(f) = feature_coord[f]`` only). When every kept coordinate is an angle (``x = (cos q_K,
        sin q_K)``, gains included), from one cosine and one sine, written into one buffer when ``q`` and ``qd``
        need no gradient (training: they are data).
        """
        N = q.shape[0]
        if self._angles_only:        # every kept coordinate an angle: x = (cos q_K, sin q_K), paired by coordinate
            if self._removed:
                q, qd = q.index_select(1, self.keep_index), qd.index_select(1, self.keep_index)
            m = q.shape[1]
            cq, sq = torch.cos(q), torch.sin(q)
            dfeat = torch.cat([-sq, cq], 1)
            if self._gained:         # a joint's (cos, sin) and their derivatives share its gain
                dfeat.mul_(self.feature_gain)
            if torch.is_grad_enabled() and (q.requires_grad or qd.requires_grad):
                x = torch.cat([cq, sq], 1)
                x = x * self.feature_gain if self._gained else x
                return torch.cat([x, (dfeat.view(N, 2, m) * qd.unsqueeze(1)).view(N, 2 * m)]), dfeat
            S0 = q.new_empty(2 * N, 2 * m)
            torch.cat([cq, sq], 1, out=S0[:N])
            if self._gained:
                S0[:N].mul_(self.feature_gain)
            torch.mul(dfeat.view(N, 2, m), qd.unsqueeze(1), out=S0[N:].view(N, 2, m))
            return S0, dfeat
        dfeat = self.feature_derivatives(q)
        return torch.cat([self.inputs(q), dfeat * qd.index_select(1, self.feature_coord)]), dfeat

    def _forward_jacobian(self, q, qd, qdd, tau_in, power, need_c=False):
        """:meth:`forward` by the full Jacobian ``dL/dq`` (:class:`_Lagrangian`), ``dL`` included."""
        if qdd is None:
            v, w = qd.t().contiguous(), None                                            # (n, N)
        else:
            v, w = torch.stack([qd.t(), qdd.t()])                                       # one copy
        need_cg = qdd is None or tau_in is not None or need_c
        out, a, cg, tau = self._dynamics(q, v, w, need_cg=need_cg)
        out["a"] = a.t()
        if need_cg:
            out["c"] = cg.t() - out["g"]
            if tau_in is not None:
                out["qdd_fwd"] = cholesky_solve(out["L"], tau_in - cg.t())
        if qdd is not None:
            out["tau"] = tau.t()
            if power:
                out["power"] = (v * tau).sum(0)                                        # dE/dt = qd^T tau
        return out


class _Terms(dict):
    """:meth:`LagrangianNet.forward`'s dict on the tangent path: ``dL`` is computed on first access.

    ``dL`` ``(n, N, n, n)`` comes from :meth:`LagrangianNet.lower` (the full Jacobian), so that training never
    builds it.
    """

    def __init__(self, net: LagrangianNet, q: torch.Tensor, terms: dict, row_scale: torch.Tensor | None = None):
        super().__init__(terms)
        self._net, self._q, self._row_scale = net, q, row_scale

    def __missing__(self, key):
        if key != "dL":
            raise KeyError(key)
        dL = self._net.lower(self._q)["dL"]                                   # (n, N, n, n)
        if self._row_scale is not None:
            dL = dL * self._row_scale[:, None]
        self["dL"] = dL
        return dL


class _Lagrangian(torch.autograd.Function):
    """The network with its Jacobian and the Euler-Lagrange terms as one autograd node.

    The network's :func:`~sysid.identifiers.delan.jacobian_mlp.mlp_forward` and the Euler-Lagrange terms'
    :func:`~sysid.identifiers.delan.euler_lagrange.el_forward`; the node's backward runs their hand-written reverse
    passes.

    ``apply(S0, N, v, w, lower, offset, potential, need_cg, activation, *params)`` returns
    ``(L, dL, g, a, cg, tau, V)`` as :func:`el_forward` does. Gradients flow to ``S0`` and the parameters
    (first order only); ``v`` and ``w`` are data.
    """

    @staticmethod
    def forward(ctx, S0, N, v, w, lower, offset, potential, need_cg, activation, *params):
        Y, mlp_saved = mlp_forward(S0, N, activation, params)
        outs, el_saved = el_forward(Y, v, w, lower, offset, potential, need_cg)
        ctx.set_materialize_grads(False)
        ctx.N, ctx.potential, ctx.activation, ctx.n_mlp, ctx.n_el = N, potential, activation, len(mlp_saved), \
            len(el_saved)
        ctx.save_for_backward(*mlp_saved, *el_saved, *params)
        return outs

    @staticmethod
    @once_differentiable
    def backward(ctx, *grads):
        if ctx.needs_input_grad[2] or ctx.needs_input_grad[3]:
            raise RuntimeError("LagrangianNet: gradients with respect to qd / qdd are not implemented")
        t = ctx.saved_tensors
        mlp_saved, el_saved, params = t[:ctx.n_mlp], t[ctx.n_mlp:ctx.n_mlp + ctx.n_el], t[ctx.n_mlp + ctx.n_el:]
        g_Y = el_backward(grads, el_saved, ctx.potential)
        g_S0, g_params = mlp_backward(g_Y, mlp_saved, params, ctx.N, ctx.activation, ctx.needs_input_grad[0])
        return (g_S0, None, None, None, None, None, None, None, None, *g_params)


def cholesky_solve(L: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """``(L L^T)^-1 rhs`` for lower-triangular ``L`` ``(N, n, n)`` and ``rhs`` ``(N, n)``.

    One ``cholesky_solve`` (both triangles; on CPU a batch of small systems costs about what one of two
    ``solve_triangular`` calls did).
    """
    return torch.cholesky_solve(rhs.unsqueeze(-1), L).squeeze(-1)


def spd_solve(L: torch.Tensor, C: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """``(L L^T + C)^-1 rhs`` ``(N, n)`` for lower-triangular ``L`` ``(N, n, n)`` and a symmetric ``C`` ``(n, n)``.

    ``C`` is shared by the samples and ``L L^T + C`` positive definite; ``rhs`` is ``(N, n)``.
    One Cholesky factorization ``F`` of the sum; the backward pass reuses it instead of differentiating the
    factorization: with ``x`` the solution and ``lam = (L L^T + C)^-1 dl/dx``, ``dl/drhs = lam``,
    ``dl/dC = -sum_N lam x^T`` and ``dl/dL = -(lam x^T + x lam^T) L`` (first order only).
    """
    return _SPDSolve.apply(L, C, rhs)


class _SPDSolve(torch.autograd.Function):
    """:func:`spd_solve` as one autograd node."""

    @staticmethod
    def forward(ctx, L, C, rhs):
        F = torch.linalg.cholesky(torch.baddbmm(C, L, L.transpose(1, 2)))
        x = torch.cholesky_solve(rhs.unsqueeze(-1), F)                            # (N, n, 1)
        ctx.save_for_backward(L, F, x)
        return x.squeeze(-1)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):
        L, F, x = ctx.saved_tensors
        lam = torch.cholesky_solve(grad.unsqueeze(-1), F)                         # (N, n, 1)
        G = lam @ x.transpose(1, 2)                                               # lam x^T, (N, n, n)
        gL = -torch.baddbmm(G, x, lam.transpose(1, 2)) @ L if ctx.needs_input_grad[0] else None
        gC = -G.sum(0) if ctx.needs_input_grad[1] else None
        return gL, gC, lam.squeeze(-1)
