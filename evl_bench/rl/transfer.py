"""Weight transfer from the movement-only pretraining (``explore_pretrain``) to a policy with perception
actions (route (a) of issue 40: docs/rl-agent.md, "Training route for issue 40").

The pretraining policy is the full model's network (the same phi_img, phi_res, LSTMs and value head
over the same observation keys) with a 5-way head over the movements. The fine-tuned policy differs
only in its head's rows: ``transfer_state`` copies every tensor, the movement rows of the head
included, and gives each perception row (Annotate = 5, Collect = 6) a zero weight, so that its logit
is a constant, its bias. ``perception_biases`` chooses those biases so that the new policy takes each
perception action with a given probability on a reference observation (``reference_observation``:
the first step of an episode, LSTM state zero, zero image and F_t, S_t and P_t all unknown), leaving
the movement logits, and so the relative odds of the movements, exactly as pretrained on every
observation. Elsewhere the perception rates are only near the targets (the movement logits' scale
varies from state to state); PPO moves them from there.

The default target rates are bounce's on FixedSteps-v0 val (committed results: 25.8 Annotates and
24.5 Collects per 256-step episode over the 33 episodes), the baseline the issue asks the agent to beat
with fewer annotations: fine-tuning starts from a policy that buys labels at bounce's pace, not from
the 51k policy's ~11 per episode (nor from the head of a policy whose LSTM encodes something else).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from evl_bench.actions import ANNOTATE, COLLECT, NUM_MOVES
from evl_bench.rl.checkpoints import RunSetupError
from evl_bench.taxonomy import UNKNOWN

HEAD = "action_net"
#: bounce's perception actions per step on FixedSteps-v0 val (results/evl__FixedSteps-v0/bounce/val.jsonl:
#: 852 Annotates and 810 Collects in 33 episodes of 256 steps).
BOUNCE_VAL_RATES: dict[int, float] = {ANNOTATE: 852 / (33 * 256), COLLECT: 810 / (33 * 256)}


def transfer_state(
    pretrained: Mapping[str, torch.Tensor], target: Mapping[str, torch.Tensor], biases: Mapping[int, float]
) -> dict[str, torch.Tensor]:
    """The target policy's state: every tensor of the pretrained policy (same names, same shapes), its
    5-row head as the target head's first rows, each further row ``k`` a zero weight with bias
    ``biases[k]``. ValueError if a name or shape other than the head's rows differs."""
    if set(pretrained) != set(target):
        raise ValueError(
            f"the pretrained and the target policy differ in parameters: "
            f"{sorted(set(pretrained) ^ set(target))[:6]} (another variant's network?)"
        )
    out: dict[str, torch.Tensor] = {}
    for key, dst in target.items():
        src = pretrained[key]
        if key.startswith(HEAD + "."):
            if src.shape[0] != NUM_MOVES or src.shape[1:] != dst.shape[1:] or dst.shape[0] < NUM_MOVES:
                raise ValueError(
                    f"{key}: cannot put a head of shape {tuple(src.shape)} into {tuple(dst.shape)}"
                )
            new = torch.zeros_like(dst, dtype=torch.float32)
            new[:NUM_MOVES] = src.float()
            if key == HEAD + ".bias":
                for k in range(NUM_MOVES, dst.shape[0]):
                    new[k] = float(biases[k])
            out[key] = new
        elif src.shape != dst.shape:
            raise ValueError(
                f"{key}: pretrained shape {tuple(src.shape)} != target {tuple(dst.shape)} "
                "(another image size, backbone or variant?)"
            )
        else:
            out[key] = src.float()
    return out


def perception_biases(
    p_each_at_zero: float, n_perception: int, rates: Mapping[int, float]
) -> dict[int, float]:
    """Biases b_k of the zero-weight perception rows k = 5, 6, ... so that P(k) = ``rates[k]``.

    ``p_each_at_zero`` is P(k) with every perception row all zero (each then has logit 0), which gives
    the movements' sum S = sum_i exp(m_i) = (1 - n p0) / p0; P(k) = e^b_k / (S + sum_j e^b_j) = r_k
    solves to b_k = log(r_k S / (1 - sum_j r_j))."""
    total = sum(rates.values())
    if not 0 < p_each_at_zero < 1 / n_perception or not 0 <= total < 1 or min(rates.values(), default=1) <= 0:
        raise ValueError(f"bad probabilities: p0={p_each_at_zero}, rates={dict(rates)}")
    s = (1 - n_perception * p_each_at_zero) / p_each_at_zero
    return {k: math.log(r * s / (1 - total)) for k, r in rates.items()}


def reference_observation(space: gym.spaces.Dict) -> dict[str, np.ndarray]:
    """One observation with no perception in it: zero image and F_t, S_t and P_t all ``UNKNOWN``."""
    obs: dict[str, np.ndarray] = {}
    for key, sub in space.spaces.items():
        shape, dtype = sub.shape or (), sub.dtype or np.float32
        fill = UNKNOWN if key in ("segmentation", "propagated") else 0
        obs[key] = np.full((1, *shape), fill, dtype=dtype)
    return obs


def action_probabilities(policy: Any, observation: dict[str, np.ndarray]) -> np.ndarray:
    """The policy's action probabilities on ``observation`` (a batch of one) at an episode's start."""
    obs, _ = policy.obs_to_tensor({k: v[0] for k, v in observation.items()})
    zeros = torch.zeros(policy.lstm_hidden_state_shape, device=policy.device)
    with torch.no_grad():
        dist, _ = policy.get_distribution(obs, (zeros, zeros.clone()), torch.ones(1, device=policy.device))
    return dist.distribution.probs[0].cpu().numpy().astype(np.float64)


def load_pretrained(
    policy: Any, pretrained: Mapping[str, torch.Tensor], rates: Mapping[int, float]
) -> dict[int, float]:
    """Load ``pretrained`` (an ``explore_pretrain`` policy's state) into ``policy`` (a 5-, 6- or 7-action
    policy of the same network) with perception rates ``rates`` (those of its actions) at the
    reference observation; returns the perception biases set."""
    n_actions = int(policy.action_space.n)
    perception = list(range(NUM_MOVES, n_actions))
    rates = {k: float(rates[k]) for k in perception}
    target = policy.state_dict()
    zero = {k: 0.0 for k in perception}
    policy.load_state_dict(transfer_state(pretrained, target, zero))
    if not perception:
        return {}
    p0 = action_probabilities(policy, reference_observation(policy.observation_space))[NUM_MOVES]
    biases = perception_biases(float(p0), len(perception), rates)
    policy.load_state_dict(transfer_state(pretrained, target, biases))
    return biases


def load_pretrained_perception(
    policy: Any, pretrained: Mapping[str, torch.Tensor], rates: Mapping[int, float]
) -> dict[int, float]:
    """Load ``pretrained`` (an ``explore_pretrain`` policy's state) into a ``learnt_perception`` policy
    (3 actions: move on, Annotate, Collect), whose movements the pretraining itself then makes
    (``evl_bench.rl.mover``): every tensor but the head; the head all zero weights, so that the policy
    takes Annotate and Collect at ``rates`` (keyed by the env's actions) on every observation at first;
    returns the biases set (keyed by the env's actions)."""
    rate = {k: float(rates[k]) for k in (ANNOTATE, COLLECT)}
    if min(rate.values()) <= 0 or sum(rate.values()) >= 1:
        raise RunSetupError(f"bad perception rates {rate}")
    target = policy.state_dict()
    head = {k for k in target if k.startswith(HEAD + ".")}
    trunk = {k: v for k, v in target.items() if k not in head}
    if set(trunk) != {k for k in pretrained if not k.startswith(HEAD + ".")}:
        raise RunSetupError(
            "the pretrained and the target policy differ in parameters (another variant's network?)"
        )
    out = {}
    for key, dst in trunk.items():
        if pretrained[key].shape != dst.shape:
            raise RunSetupError(
                f"{key}: pretrained shape {tuple(pretrained[key].shape)} != target {tuple(dst.shape)}"
            )
        out[key] = pretrained[key].float()
    move_on = 1 - sum(rate.values())
    biases = {k: math.log(r / move_on) for k, r in rate.items()}
    for key in head:
        out[key] = torch.zeros_like(target[key], dtype=torch.float32)
    out[HEAD + ".bias"][1] = biases[ANNOTATE]
    out[HEAD + ".bias"][2] = biases[COLLECT]
    policy.load_state_dict(out)
    return biases
