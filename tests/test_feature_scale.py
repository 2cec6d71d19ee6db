"""DeLaN's ``feature_scale``: each joint's input features times a gain, the same as scaling the first layer."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sysid
from sysid.errors import ModelError
from sysid.identifiers import DeLaN, load_model
from sysid.identifiers.delan.model import resolve_feature_scale
from sysid.identifiers.delan.net import LagrangianNet


def _pair(n, revolute, gains, invariant=()):
    """A network with ``feature_scale=gains`` and one without, its first layer's columns times the gains."""
    torch.manual_seed(0)
    a = LagrangianNet(n, revolute, invariant=invariant, feature_scale=gains).double()
    with torch.no_grad():
        for p in a.parameters():
            p.add_(0.05 * torch.randn_like(p))
    b = LagrangianNet(n, revolute, invariant=invariant).double()
    b.load_state_dict(a.state_dict())
    with torch.no_grad():
        b.layers[0].weight.mul_(a.feature_gain.to(torch.float64))
    return a, b


@pytest.mark.parametrize("n,revolute,invariant", [(2, [True, True], ()), (3, [False, True, True], ()),
                                                  (7, [True] * 7, (0,)), (6, [True, False] * 3, ())])
@pytest.mark.parametrize("method", ["jacobian", "tangent"])
def test_a_gain_is_a_scaled_first_layer(n, revolute, invariant, method):
    gains = np.linspace(0.3, 1.7, n)
    a, b = _pair(n, revolute, gains, invariant)
    assert a.layers[0].in_features == b.layers[0].in_features
    gen = torch.Generator().manual_seed(1)
    q, qd, qdd, w = (torch.randn(11, n, generator=gen, dtype=torch.float64) for _ in range(4))
    out_a = a(q, qd, qdd, tau_in=w, method=method)
    out_b = b(q, qd, qdd, tau_in=w, method=method)
    for key in ("L", "g", "c", "tau", "qdd_fwd"):
        assert torch.allclose(out_a[key], out_b[key], rtol=1e-11, atol=1e-12), key
    # and it changes the function of the same weights
    plain = LagrangianNet(n, revolute, invariant=invariant).double()
    plain.load_state_dict(a.state_dict())
    assert not torch.allclose(plain(q, qd, qdd, method=method)["tau"], out_a["tau"])


def test_unit_gains_are_the_plain_network():
    a = LagrangianNet(7, [True] * 7, feature_scale=[1.0] * 7)
    assert not a._gained
    b = LagrangianNet(7, [True] * 7)
    b.load_state_dict(a.state_dict())
    q = torch.randn(5, 7)
    assert torch.equal(a(q, q, q)["tau"], b(q, q, q)["tau"])


def test_the_option_by_joint_name_fits_saves_and_loads(tmp_path):
    from sysid.data import generate_excitation

    reacher = sysid.load_robot("reacher")
    data = generate_excitation(reacher, count=1, duration=2.0, rate=50.0, seed=0)
    model = DeLaN(reacher, epochs=2, feature_scale={"joint2": 0.3}).fit(data)
    np.testing.assert_allclose(model.module.net.feature_gain.numpy()[[1, 3]], 0.3)
    model.save(tmp_path / "m")
    again = load_model(tmp_path / "m")
    assert again.config["feature_scale"] == {"joint2": 0.3}
    np.testing.assert_array_equal(again.predict(data.q, data.qd, data.qdd).tau,
                                  model.predict(data.q, data.qd, data.qdd).tau)


@pytest.mark.parametrize("value,message", [
    ([1.0], r"takes 2 gains \(one per joint\)"),
    ("0.3", "takes 2 gains"),
    ([1.0, 0.0], "feature_scale of 'joint2' must be a finite number > 0, got 0.0"),
    ([1.0, float("nan")], "must be a finite number > 0"),
    ({"elbow": 0.3}, r"names \['elbow'\], not joints of 'reacher'"),
    ([True, 1.0], "must be a finite number > 0, got True"),
])
def test_bad_feature_scales_are_one_line(value, message):
    reacher = sysid.load_robot("reacher")
    with pytest.raises(ModelError, match=message) as err:
        resolve_feature_scale(reacher, value)
    assert "\n" not in str(err.value)
    with pytest.raises(ModelError, match=message):
        DeLaN(reacher, feature_scale=value).build_model()


def test_a_scaled_network_gives_its_last_joint_the_default_gain():
    """The arms (scaled): the last joint's features at SCALED_LAST_GAIN unless given; unscaled or a prior: none."""
    from sysid.data import generate_excitation
    from sysid.identifiers.delan import SCALED_LAST_GAIN

    ur5 = sysid.load_robot("ur5")
    data = generate_excitation(ur5, count=2, duration=2.0, rate=25.0, seed=0)
    model = DeLaN(ur5, epochs=1).fit(data)
    assert model.config["scale"] is True
    assert model.config["feature_scale"] == [1.0] * 5 + [SCALED_LAST_GAIN] and SCALED_LAST_GAIN == 0.3
    np.testing.assert_allclose(model.module.net.feature_gain.numpy()[model.module.net.feature_coord.numpy() == 5], 0.3)
    given = DeLaN(ur5, epochs=1, feature_scale=None).fit(data)
    assert given.config["feature_scale"] is None and not given.module.net._gained
    assert DeLaN(ur5, epochs=1, prior="urdf", prior_weight=1.0).fit(data).config["feature_scale"] is None
    reacher = sysid.load_robot("reacher")
    small = generate_excitation(reacher, count=1, duration=2.0, rate=50.0, seed=0)
    plain = DeLaN(reacher, epochs=1).fit(small)
    assert plain.config["scale"] is False and plain.config["feature_scale"] is None
