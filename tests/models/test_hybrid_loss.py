import math

import pytest
import torch

from coralmeter.models.losses import LOSS_PRESETS, CoralLoss, HybridLoss, LossWeights, gaussian_nll


def test_presets_are_the_papers_table():
    table = {  # alpha, beta, delta, gamma
        "loss1": (0.5, 0.35, 0.20, 0.1), "loss2": (0.5, 0.15, 0.0, 0.1), "loss3": (0.5, 0.15, 0.20, 0.1),
        "loss4": (0.5, 0.35, 0.0, 0.1), "loss5": (0.3, 0.35, 0.20, 0.1), "loss6": (0.3, 0.0, 0.0, 0.1),
    }
    for name, (alpha, beta, delta, gamma) in table.items():
        assert LOSS_PRESETS[name] == LossWeights(alpha=alpha, beta=beta, delta=delta, gamma=gamma)
    defaults = CoralLoss()
    assert defaults.losses["volume"].weights == LOSS_PRESETS["loss5"]
    assert defaults.losses["surface_area"].weights == LOSS_PRESETS["loss6"]


def test_numbers_by_hand():
    mu, log_var, y = torch.tensor([2.0, 1.0]), torch.tensor([0.0, math.log(4.0)]), torch.tensor([1.0, 2.0])
    weights = LossWeights(alpha=0.5, beta=0.3, delta=0.2, gamma=0.1)
    total, terms = HybridLoss(weights, eps=0.0)(mu, log_var, y)
    nll_linear = (0.5 * (0 + 1) + 0.5 * (math.log(4) + 1 / 4)) / 2
    # log space: s = log_var - 2 log mu
    s = [0 - 2 * math.log(2), math.log(4) - 0]
    nll_log = (0.5 * (s[0] + math.log(2) ** 2 / math.exp(s[0])) + 0.5 * (s[1] + math.log(2) ** 2 / math.exp(s[1]))) / 2
    mae, rel = 1.0, (1 / 1 + 1 / 2) / 2
    probabilistic = 0.5 * nll_linear + 0.5 * nll_log
    deterministic = 0.2 * mae + 0.3 * math.log(mae) + 0.5 * rel
    assert terms["nll_linear"].item() == pytest.approx(nll_linear)
    assert terms["nll_log"].item() == pytest.approx(nll_log)
    assert terms["relative_error"].item() == pytest.approx(rel)
    assert total.item() == pytest.approx(0.1 * probabilistic + 0.4 * deterministic)


def test_loss6_is_relative_error_and_nll_only():
    mu, log_var, y = torch.tensor([3.0]), torch.tensor([0.0]), torch.tensor([2.0])
    total, terms = HybridLoss("loss6")(mu, log_var, y)
    expected = 0.1 * (0.3 * terms["nll_linear"] + 0.7 * terms["nll_log"]) + 0.4 * 0.5
    assert total.item() == pytest.approx(expected.item())


def test_gradcheck_float64():
    torch.manual_seed(0)
    mu = (torch.rand(5, dtype=torch.float64) + 0.5).requires_grad_()
    log_var = torch.randn(5, dtype=torch.float64, requires_grad=True)
    y = torch.rand(5, dtype=torch.float64) + 0.5
    for preset in LOSS_PRESETS:
        loss = HybridLoss(preset)
        assert torch.autograd.gradcheck(lambda m, v: loss(m, v, y)[0], (mu, log_var))


def test_gaussian_nll_matches_torch():
    torch.manual_seed(0)
    y, mean, log_var = torch.randn(6), torch.randn(6), torch.randn(6)
    expected = torch.nn.functional.gaussian_nll_loss(mean, y, log_var.exp(), reduction="none", eps=0.0)
    torch.testing.assert_close(gaussian_nll(y, mean, log_var), expected)


@pytest.mark.parametrize("extreme", [-1e4, -80.0, 80.0, 1e4])
def test_extreme_log_variance_is_finite(extreme):
    mu = torch.tensor([1e-3, 5.0], requires_grad=True)
    log_var = torch.full((2,), extreme, requires_grad=True)
    total, _ = HybridLoss("loss5")(mu, log_var, torch.tensor([2.0, 1e-2]))
    total.backward()
    assert torch.isfinite(total) and torch.isfinite(mu.grad).all() and torch.isfinite(log_var.grad).all()


def test_perfect_prediction_keeps_log_mae_finite():
    y = torch.tensor([0.5, 1.5])
    total, terms = HybridLoss("loss5")(y.clone(), torch.zeros(2), y)
    assert torch.isfinite(total) and terms["log_mae"].item() == pytest.approx(math.log(1e-8))


def test_bad_input():
    with pytest.raises(ValueError, match="unknown loss preset 'loss7'"):
        HybridLoss("loss7")
    with pytest.raises(ValueError, match="targets must be positive"):
        HybridLoss()(torch.ones(2), torch.zeros(2), torch.tensor([1.0, 0.0]))
    with pytest.raises(ValueError, match="must have the same shape"):
        HybridLoss()(torch.ones(2), torch.zeros(3), torch.ones(2))


def test_coral_loss_sums_targets():
    outputs = {"volume": (torch.tensor([0.1]), torch.tensor([-4.0])), "surface_area": (torch.tensor([2.0]), torch.tensor([0.0]))}
    targets = {"volume": torch.tensor([0.12]), "surface_area": torch.tensor([2.5])}
    total, terms = CoralLoss()(outputs, targets)
    assert total.item() == pytest.approx((terms["volume/total"] + terms["surface_area/total"]).item())
