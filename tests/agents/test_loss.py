"""Tests of the clip + KL PPO loss and of whole-batch advantage standardisation (SPEC 5).

Each term is recomputed here from the paper's formulas (eq. 4) on a small hand-made
batch, with ``torch.distributions.Beta`` and plain tensor arithmetic, so that a wrong
coefficient, sign, clipping or a silently ignored keyword in the module shows up.
"""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch import distributions as D
from torchrl.modules import ValueOperator

from neural_homeostat.agents.loss import (LOSS_KEYS, ClipKLPPOLoss, standardise_advantage,
                                          total_loss)
from neural_homeostat.agents.models import make_actor, make_critic

OBS_DIM, ACT_DIM, HIDDEN = 3, 2, (8, 4)
# SPEC 5, written out by hand.
EPS_CLIP, C1, VALUE_CLIP, C2, C3 = 0.3, 0.5, 10.0, 0.001, 0.001

# The hand-made batch: log rho = new - old log-prob, advantages, and the offsets of the
# stored value and of the target from the critic's current value. Some ratios fall
# outside [0.7, 1.3] and some value moves exceed 10, on both sides.
LOG_RATIO = torch.tensor([0.5, -0.5, 0.1, -0.1, 0.2, -0.6, 0.0, 0.3])
ADVANTAGE = torch.tensor([1.0, -1.0, 2.0, -2.0, 0.5, 1.5, -0.5, -1.0])
OLD_VALUE_OFFSET = torch.tensor([15.0, -15.0, 3.0, -3.0, 0.0, 12.0, -20.0, 1.0])
TARGET_OFFSET = torch.tensor([20.0, 5.0, -2.0, 0.0, 1.0, -3.0, -30.0, 4.0])
N = LOG_RATIO.numel()


@pytest.fixture
def nets():
    torch.manual_seed(0)
    # A head gain of 1 moves alpha and beta well away from 1.69, so the terms differ
    # from one sample to the next.
    actor = make_actor(OBS_DIM, ACT_DIM, hidden=HIDDEN, head_gain=1.0)
    critic = make_critic(OBS_DIM, hidden=HIDDEN)
    return actor, critic


def current(actor, critic, obs: torch.Tensor, action: torch.Tensor):
    """The current policy's alpha, beta, log-prob of ``action``, and the current value."""
    with torch.no_grad():
        td = actor.module[0](TensorDict({"observation": obs}, [obs.shape[0]]))
        alpha, beta = td["alpha"], td["beta"]
        log_prob = D.Beta(alpha, beta).log_prob(action).sum(-1)
        value = critic(TensorDict({"observation": obs}, [obs.shape[0]]))["state_value"]
    return alpha, beta, log_prob, value


def hand_batch(actor, critic, log_ratio=LOG_RATIO, advantage=ADVANTAGE) -> TensorDict:
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(N, OBS_DIM, generator=g)
    action = torch.rand(N, ACT_DIM, generator=g).clamp(0.05, 0.95)
    _, _, log_prob, value = current(actor, critic, obs, action)
    return TensorDict({
        "observation": obs,
        "action": action,
        "action_log_prob": log_prob - log_ratio,
        "advantage": advantage.unsqueeze(-1).clone(),
        "state_value": value + OLD_VALUE_OFFSET.unsqueeze(-1),
        "value_target": value + TARGET_OFFSET.unsqueeze(-1),
    }, [N])


def test_the_loss_keeps_every_spec_coefficient_it_is_given(nets):
    loss = ClipKLPPOLoss(*nets)
    assert loss.clip_epsilon.item() == pytest.approx(EPS_CLIP)
    assert loss.critic_coeff.item() == pytest.approx(C1)
    assert loss.clip_value.item() == pytest.approx(VALUE_CLIP)
    assert loss.entropy_coeff.item() == pytest.approx(C2)
    assert loss.kl_coeff.item() == pytest.approx(C3)
    assert loss.normalize_advantage is False
    assert loss.loss_critic_type == "l2"


def test_the_loss_reads_the_log_prob_key_the_actor_writes(nets):
    loss = ClipKLPPOLoss(*nets)
    assert loss.tensor_keys.sample_log_prob == "action_log_prob"
    assert loss.tensor_keys.value == "state_value"
    assert set(LOSS_KEYS) <= set(loss.out_keys)


def test_clipped_surrogate_matches_the_hand_computation(nets):
    td = hand_batch(*nets)
    out = ClipKLPPOLoss(*nets)(td)
    rho = LOG_RATIO.exp()
    surrogate = torch.minimum(rho * ADVANTAGE,
                              rho.clamp(1 - EPS_CLIP, 1 + EPS_CLIP) * ADVANTAGE)
    assert out["loss_objective"].item() == pytest.approx(-surrogate.mean().item(), abs=1e-5)
    clipped = ((rho < 1 - EPS_CLIP) | (rho > 1 + EPS_CLIP)).float().mean()
    assert out["clip_fraction"].item() == pytest.approx(clipped.item())


def test_clipped_value_loss_matches_the_hand_computation(nets):
    td = hand_batch(*nets)
    out = ClipKLPPOLoss(*nets)(td)
    v = current(*nets, td["observation"], td["action"])[3].squeeze(-1)
    v_old, target = td["state_value"].squeeze(-1), td["value_target"].squeeze(-1)
    v_clipped = v_old + (v - v_old).clamp(-VALUE_CLIP, VALUE_CLIP)
    by_hand = C1 * torch.maximum((v - target) ** 2, (v_clipped - target) ** 2).mean()
    assert out["loss_critic"].item() == pytest.approx(by_hand.item(), rel=1e-5)
    # The offsets of 15, -15, 12 and -20 exceed the clip; 3, -3, 0 and 1 do not.
    assert out["value_clip_fraction"].item() == pytest.approx(0.5)


def test_entropy_loss_is_minus_c2_times_the_summed_beta_entropy(nets):
    td = hand_batch(*nets)
    out = ClipKLPPOLoss(*nets)(td)
    alpha, beta, _, _ = current(*nets, td["observation"], td["action"])
    entropy = D.Beta(alpha, beta).entropy().sum(-1).mean()
    assert out["loss_entropy"].item() == pytest.approx(-C2 * entropy.item(), rel=1e-5)
    assert out["entropy"].item() == pytest.approx(entropy.item(), rel=1e-5)


def test_kl_loss_is_c3_times_the_mean_of_rho_minus_one_minus_log_rho(nets):
    td = hand_batch(*nets)
    out = ClipKLPPOLoss(*nets)(td)
    rho = LOG_RATIO.exp()
    kl = ((rho - 1) - LOG_RATIO).mean()
    assert out["loss_kl"].item() == pytest.approx(C3 * kl.item(), rel=1e-4)
    assert out["kl_estimate"].item() == pytest.approx(kl.item(), rel=1e-4)
    assert not out["kl_estimate"].requires_grad


def test_kl_loss_is_exactly_zero_when_the_policy_has_not_changed(nets):
    td = hand_batch(*nets, log_ratio=torch.zeros(N))
    out = ClipKLPPOLoss(*nets)(td)
    assert out["loss_kl"].item() == 0.0
    assert out["kl_estimate"].item() == 0.0


def test_kl_loss_is_positive_after_the_policy_changes(nets):
    actor, critic = nets
    td = hand_batch(actor, critic, log_ratio=torch.zeros(N))
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.3 * torch.randn_like(p))
    out = ClipKLPPOLoss(actor, critic)(td)
    assert out["loss_kl"].item() > 0.0


def test_the_loss_does_not_renormalise_the_advantage_per_minibatch(nets):
    # A constant advantage would become 0 if standardised; here it must stay 2.
    td = hand_batch(*nets, log_ratio=torch.zeros(N), advantage=torch.full((N,), 2.0))
    out = ClipKLPPOLoss(*nets)(td)
    assert out["loss_objective"].item() == pytest.approx(-2.0, abs=1e-5)


def test_total_loss_is_the_sum_of_the_four_loss_terms(nets):
    out = ClipKLPPOLoss(*nets)(hand_batch(*nets))
    by_hand = (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
               + out["loss_kl"])
    assert torch.equal(total_loss(out), by_hand)


def test_gradient_reaches_every_actor_and_critic_parameter_from_the_total_loss(nets):
    actor, critic = nets
    total_loss(ClipKLPPOLoss(actor, critic)(hand_batch(actor, critic))).backward()
    for name, p in [*actor.named_parameters(), *critic.named_parameters()]:
        assert p.grad is not None, name
        assert p.grad.abs().sum() > 0, name


def test_the_kl_gradient_alone_reaches_the_actor(nets):
    actor, critic = nets
    ClipKLPPOLoss(actor, critic)(hand_batch(actor, critic))["loss_kl"].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.parameters())


def test_standardise_advantage_uses_the_whole_batch_not_each_environment():
    g = torch.Generator().manual_seed(2)
    # 10 environments x 30 steps, each environment with its own offset.
    adv = torch.randn(10, 30, 1, generator=g) + torch.arange(10.0).view(10, 1, 1)
    td = standardise_advantage(TensorDict({"advantage": adv.clone()}, [10, 30]))
    by_hand = (adv - adv.mean()) / adv.std(correction=0)
    assert torch.allclose(td["advantage"], by_hand, atol=1e-5)
    assert td["advantage"].mean().abs() < 1e-5
    assert td["advantage"].std(correction=0).item() == pytest.approx(1.0, abs=1e-5)
    # Per environment the means stay apart: it was not standardised per environment.
    assert td["advantage"].mean(dim=(1, 2)).std() > 0.5


def _loss_and_grads(loss, actor, critic, td):
    for p in [*actor.parameters(), *critic.parameters()]:
        p.grad = None
    out = loss(td.clone())
    total_loss(out).backward()
    return out, [p.grad.clone() for p in [*actor.parameters(), *critic.parameters()]]


def test_the_direct_policy_and_critic_calls_are_torchrls_bit_for_bit(nets):
    # The loss calls the project's actor network and critic without tensordict.nn's
    # modules around them; TorchRL's own path (the actor's get_dist, ValueOperator's
    # forward) must give the same bits, values and gradients alike.
    actor, critic = nets
    td = hand_batch(actor, critic)
    direct = ClipKLPPOLoss(actor, critic)
    assert direct._policy is not None
    out, grads = _loss_and_grads(direct, actor, critic, td)
    plain_critic = ValueOperator(critic.module, in_keys=critic.in_keys,
                                 out_keys=critic.out_keys)  # the same network
    torchrl_path = ClipKLPPOLoss(actor, plain_critic)
    torchrl_path._policy = None
    ref, ref_grads = _loss_and_grads(torchrl_path, actor, critic, td)
    for key in ref.keys():
        assert torch.equal(out[key], ref[key]), key
    for got, want in zip(grads, ref_grads):
        assert torch.equal(got, want)


def test_another_actor_takes_torchrls_path(nets):
    from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictSequential
    actor, critic = nets
    assert ClipKLPPOLoss(actor, critic)._policy is not None
    # an actor whose network is itself a sequence of modules is not the project's
    wrapped = ProbabilisticTensorDictSequential(TensorDictSequential(actor.module[0]),
                                                actor.module[1])
    loss = ClipKLPPOLoss(wrapped, critic)
    assert loss._policy is None
    td = hand_batch(actor, critic)
    ref = ClipKLPPOLoss(actor, critic)(td.clone())
    assert torch.allclose(loss(td.clone())["loss_objective"], ref["loss_objective"])
