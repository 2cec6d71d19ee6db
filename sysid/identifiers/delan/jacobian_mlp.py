"""A multilayer perceptron that carries the Jacobian of its output, with the backward pass written out.

DeLaN's full-Jacobian path (:meth:`sysid.identifiers.delan.net.LagrangianNet.forward` up to a few coordinates,
and :meth:`~sysid.identifiers.delan.net.LagrangianNet.lower`) needs ``dL/dq``. Forward-mode differentiation
through the layers gives it in closed form: for ``h_{l+1} = sigma(z_l)``, ``z_l = W_l h_l + b_l`` and an input
Jacobian ``J_0[k] = dx/dq_k``::

    J_{l+1}[k] = sigma'(z_l) * (J_l[k] W_l^T)        k = 0 .. n-1
    y = W_out h_L + b_out,    dy/dq_k = J_L[k] W_out^T

The value rows and the ``n`` Jacobian rows are stacked, ``S_l = [h_l; J_l[0]; ...; J_l[n-1]]``
(``((n+1) N, width)``), so each layer is *one* matrix product ``Z = S_l W_l^T`` for the value and all
directional derivatives at once. Autograd through these expressions would record some twenty small operations
per layer; :func:`mlp_backward` instead writes the reverse pass out (``g_X = d loss / d X``)::

    g_ZJ = g_J' * sigma'(z)                      (n, N, w)
    g_z  = g_h' * sigma'(z) + (sum_k g_J'[k] * ZJ[k]) * sigma''(z)
    g_W  = g_Z^T S_l,   g_b = sum_rows g_z,   g_S_l = g_Z W_l        with g_Z = [g_z; g_ZJ]

which is about a third of the operations and the same matrix products (``tests/test_delan_net_grads.py``
checks it by finite differences, and DeLaN's gradients end to end against plain autograd to 1e-10 in
float64). First order only: no double backward and no ``torch.func`` transforms through it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F

__all__ = ["ACTIVATIONS", "SLOPE_RATIOS", "CURVATURES", "mlp_forward", "mlp_backward", "mlp_parameters",
           "stack_rows"]

_Act = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


def _tanh(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    t = torch.tanh(z)
    return t, 1.0 - t * t


def _softplus(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return F.softplus(z), torch.sigmoid(z)


def _relu(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.relu(z), (z > 0).to(z.dtype)


def _elu(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    e = F.elu(z)
    return e, torch.where(z > 0, torch.ones_like(z), e + 1.0)


def _sin(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.sin(z), torch.cos(z)


#: activation name -> function returning ``(sigma(z), sigma'(z))``. ``relu`` has ``sigma'' = 0`` (piecewise
#: linear Jacobians), so the smooth ``softplus`` / ``tanh`` are the better choices for DeLaN.
ACTIVATIONS: dict[str, _Act] = {"softplus": _softplus, "tanh": _tanh, "relu": _relu, "elu": _elu,
                                "sin": _sin}

#: activation name -> ``(rho, c)`` with ``sigma''(z) / sigma'(z) = c * rho`` from ``(sigma(z), sigma'(z))``,
#: bounded for these activations, so the reverse pass needs only the layer's outputs; ``None`` where
#: ``sigma'' = 0``.
SLOPE_RATIOS: dict[str, Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, float]] | None] = {
    "tanh": lambda h, d: (h, -2.0),                    # (1 - tanh^2)' = -2 tanh (1 - tanh^2)
    "softplus": lambda h, d: (1.0 - d, 1.0),           # sigmoid' = sigmoid (1 - sigmoid)
    "relu": None,
    "elu": lambda h, d: ((h < 0).to(h.dtype), 1.0),    # z < 0: sigma' = sigma'' = e^z
}


#: ``x * (1 - h^2)`` (``sigma'(z) x`` for ``h = tanh(z)``) in one kernel, written into ``grad_input`` (may be ``x``)
_tanh_grad_ = torch.ops.aten.tanh_backward.grad_input

#: ``sigma''(z)`` from ``(sigma(z), sigma'(z))`` for the activations whose ratio is unbounded (the reverse
#: pass then keeps the Jacobian rows before the multiplication by ``sigma'``).
CURVATURES: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "sin": lambda h, d: -h,
}
# every activation has its reverse-pass rule in exactly one of the two tables
assert set(SLOPE_RATIOS).isdisjoint(CURVATURES) and set(SLOPE_RATIOS) | set(CURVATURES) == set(ACTIVATIONS)


def _dot0(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``sum_k a[k] * b[k]`` over the first dimension (``n`` fused multiply-adds, no ``(n, ...)`` temporary)."""
    p = a[0] * b[0]
    for k in range(1, a.shape[0]):
        p.addcmul_(a[k], b[k])
    return p


def mlp_forward(S0: torch.Tensor, N: int, activation: str, params: Sequence[torch.Tensor]):
    """``Y`` ``(m, n+1, N)`` of the MLP ``params`` from stacked rows ``S0`` ``((n+1) N, d)``, and the saved state.

    The saved state is what its reverse pass needs. ``Y`` is output-major (each output's samples contiguous):
    ``Y[:, 0]`` is ``y^T``, ``Y[:, 1 + k]`` is ``(dy/dq_k)^T``; ``params`` is ``[W_1, b_1, ..., W_out, b_out]``
    (:func:`mlp_parameters`).

    Each hidden layer keeps its input ``S`` and ``sigma'`` (and, for :data:`CURVATURES` activations, its
    Jacobian rows before the scaling by ``sigma'``), and works in place on its product ``Z``: the working set
    decides the speed on a CPU.
    """
    act = ACTIVATIONS[activation]
    keep_z = activation in CURVATURES
    n = S0.shape[0] // N - 1
    S, saved = S0, []
    for W, b in zip(params[0:-2:2], params[1:-2:2]):
        Z = torch.mm(S, W.t())                            # ((n+1) N, w): value and Jacobian rows at once
        z = Z[:N]
        z.add_(b)
        if keep_z:
            h, d = act(z)
            saved += [S, d, Z[N:].clone()]                # J W^T, before the scaling by sigma'
            Z[:N] = h
        elif activation == "tanh":                       # saved as h: sigma' x = tanh_backward(x, h), one kernel
            z.tanh_()
            J = Z[N:].view(n, N, -1)
            _tanh_grad_(J, z, grad_input=J)               # J' = (1 - h^2) * (J W^T)
            saved += [S, z]
            S = Z
            continue
        else:
            h, d = act(z)
            saved += [S, d]
            Z[:N] = h
        Z[N:].view(n, N, -1).mul_(d)                      # J' = sigma'(z) * (J W^T)
        S = Z
    W, b = params[-2:]
    Y = torch.mm(W, S.t())                                # (m, (n+1) N): output-major, samples contiguous
    Y[:, :N].add_(b.unsqueeze(1))
    return Y.view(-1, n + 1, N), (S, *saved)


def mlp_backward(g_Y: torch.Tensor, saved: Sequence[torch.Tensor], params: Sequence[torch.Tensor], N: int,
                 activation: str, need_input: bool):
    """The reverse pass of :func:`mlp_forward` from ``g_Y = dl/dY``: ``(dl/dS0 or None, [dl/dparams])``."""
    keep_z = activation in CURVATURES
    per_layer = 3 if keep_z else 2
    S_out, *saved = saved
    n_layers = len(saved) // per_layer
    n = g_Y.shape[1] - 1
    grads: list[torch.Tensor] = [None] * len(params)  # type: ignore[list-item]
    g_Y = g_Y.reshape(g_Y.shape[0], -1)                   # (m, (n+1) N)
    grads[-2], grads[-1] = torch.mm(g_Y, S_out), g_Y[:, :N].sum(1)
    g_S = torch.mm(g_Y.t(), params[-2]) if n_layers or need_input else None
    for i in reversed(range(n_layers)):
        S, d = saved[per_layer * i: per_layer * i + 2]
        out = S_out if i == n_layers - 1 else saved[per_layer * (i + 1)]   # this layer's [h; J']
        w = d.shape[1]
        g_J = g_S[N:].view(n, N, w)
        # g_z += sigma''(z) * sum_k g_J[k] * (J W^T)[k]: from the kept rows J W^T (keep_z), or from the
        # outputs as (sum_k g_J[k] * J'[k]) * c * rho, since J' = sigma' * (J W^T) and sigma'' = c rho sigma'
        if keep_z:
            p = _dot0(g_J, saved[per_layer * i + 2].view(n, N, w))
            rho, c = CURVATURES[activation](out[:N], d), 1.0
        elif SLOPE_RATIOS[activation] is not None:
            p = _dot0(g_J, out[N:].view(n, N, w))
            rho, c = SLOPE_RATIOS[activation](out[:N], d)
        else:
            p = None
        g_S3 = g_S.view(n + 1, N, w)
        if activation == "tanh":                          # d is h (mlp_forward): sigma' = 1 - h^2
            _tanh_grad_(g_S3, d, grad_input=g_S3)
        else:
            g_S3.mul_(d)                                  # in place: g_Z = [g_h * sigma'; g_J * sigma']
        g_z = g_S[:N]
        if p is not None:
            g_z.addcmul_(p, rho, value=c)
        # dl/dW = g_Z^T S; as (S^T g_Z)^T when S is the narrower (the first layer's few inputs: 2.5x faster)
        g_W = torch.mm(S.t(), g_S).t() if S.shape[1] < g_S.shape[1] else torch.mm(g_S.t(), S)
        grads[2 * i], grads[2 * i + 1] = g_W, g_z.sum(0)
        g_S = torch.mm(g_S, params[2 * i]) if i or need_input else None
    return g_S, grads


def stack_rows(x: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
    """``S0 = [x; dx[0]; ...; dx[n-1]]`` ``((n+1) N, d)`` from ``x`` ``(N, d)`` and ``dx`` ``(n, N, d)``."""
    return torch.cat([x.unsqueeze(0), dx]).view(-1, x.shape[1])


def mlp_parameters(layers, head: torch.nn.Linear) -> list[torch.Tensor]:
    """``[W_1, b_1, ..., W_out, b_out]``, the parameter order of :func:`mlp_forward`."""
    return [p for lin in [*layers, head] for p in (lin.weight, lin.bias)]
