"""The RL agent and its ablations (Table 3, Tables 4/5 "learnt perception") as named variants.

A variant fixes (a) which parts of the base processor exist, (b) which reward terms the env gives,
and (c) the policy's action space and how a policy action becomes environment actions. (c) lives in
``ActionAdapter``, used by the training wrapper (``AdaptedActions``) and by the evaluation agent
(``RLAgent``) alike, so that an agent acts at evaluation exactly as it was trained.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Protocol

import gymnasium as gym

from evl_bench.actions import ANNOTATE, COLLECT, MOVEMENT_ACTIONS, NUM_ACTIONS
from evl_bench.agents.threshold import ThresholdPerception


@dataclass(frozen=True)
class Variant:
    """One configuration of the RL agent (the paper's full model or an ablation)."""

    name: str
    use_phi_img: bool = True
    use_phi_res: bool = True
    use_propagated: bool = True  # P_t is an input of phi_img
    exploration_reward: bool = True  # R^exp of eq. 4 is given
    allow_collect: bool = True  # Collect is in the action space
    threshold_perception: bool = False  # policy only moves; Annotate/Collect by the 30 %/85 % rule
    fixed_movement: bool = False  # a movement policy moves; the policy picks move-on/Annotate/Collect
    #: A first training phase, not an agent: the 5 movements on the explore env (R^exp alone, no
    #: perception: ``evl_bench.env.explore``), to initialise another variant from (``--init-from``).
    explore_pretrain: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("full"),
        Variant("no_phi_img", use_phi_img=False),
        Variant("no_phi_res", use_phi_res=False),
        Variant("no_exploration_reward", exploration_reward=False),
        Variant("no_collect_no_P", use_propagated=False, allow_collect=False),
        Variant("exploration_only", threshold_perception=True),
        Variant("learnt_perception", fixed_movement=True),
        Variant("explore_pretrain", explore_pretrain=True),
        # The same pretraining with an ablation's network (that ablation's own first phase): a policy
        # starts only from a pretraining of its own network (``pretraining_mismatch``).
        Variant("explore_pretrain_no_phi_img", use_phi_img=False, explore_pretrain=True),
        Variant("explore_pretrain_no_phi_res", use_phi_res=False, explore_pretrain=True),
        Variant("explore_pretrain_no_P", use_propagated=False, explore_pretrain=True),
    )
}


def get_variant(name: str) -> Variant:
    """The variant called ``name``; a clear error lists the valid names."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise KeyError(f"unknown RL variant {name!r}; valid: {', '.join(VARIANTS)}") from None


def network(variant: Variant) -> tuple[bool, bool, bool]:
    """What a variant's policy network reads: (phi_img, phi_res, P_t into phi_img). Two variants with
    the same network have the same tensors but for the head's rows (the action space)."""
    return variant.use_phi_img, variant.use_phi_res, variant.use_phi_img and variant.use_propagated


def pretraining_for(variant: Variant) -> Variant:
    """The movement pretraining (``explore_pretrain``...) whose network is ``variant``'s."""
    for v in VARIANTS.values():
        if v.explore_pretrain and network(v) == network(variant):
            return v
    raise KeyError(f"no movement pretraining has the network of variant {variant.name!r}")


def pretraining_mismatch(source: Variant, target: Variant) -> str | None:
    """Why ``target`` may not start from the movement pretraining ``source`` (None if it may): a
    pretraining is trained on an exploration reward, which a variant without R^exp ablates, and its
    network must be the target's own (an ablation never borrows the weights of the inputs it lacks)."""
    if not target.exploration_reward:
        return (
            f"variant {target.name!r} ablates the exploration reward, which a movement pretraining "
            "is trained on: train it from scratch (no --init-from)"
        )
    if network(source) != network(target):
        return (
            f"it is a movement pretraining of another network than {target.name}'s: start it from "
            f"its own (train-rl --variant {pretraining_for(target).name})"
        )
    return None


class MovementPolicy(Protocol):
    """What ``learnt_perception`` follows: an agent whose ``act`` returns movement actions 0..4 only,
    or a baseline (``baselines.perception.BaselineAgent``), whose ``next_move`` is its movement
    policy alone (its own perception rule is then never consulted)."""

    def reset(self, observation: dict, info: dict) -> None: ...

    def act(self, observation: dict) -> int: ...


def next_movement(policy: MovementPolicy, observation: dict) -> int:
    """The movement policy's next movement (``next_move`` when it has one, else ``act``), checked."""
    move = int(getattr(policy, "next_move", policy.act)(observation))
    if move not in MOVEMENT_ACTIONS:
        raise ValueError(f"the movement policy returned {move}; it must return movements 0..4 only")
    return move


def movement_privileged(policy: MovementPolicy | None) -> frozenset[str]:
    """The privileged information a movement policy declares (a baseline's ``privileged``; none if it
    declares nothing). The env must be made with it, and a ``learnt_perception`` agent declares it as its
    own: its path used that information even though its policy network never sees it."""
    return frozenset(getattr(policy, "privileged", frozenset())) if policy is not None else frozenset()


class ActionAdapter:
    """Maps a variant's policy action to environment actions.

    Policy action spaces: 7 actions (full and most ablations), 6 (no Collect), 5 movements
    (``exploration_only``, ``explore_pretrain``), 3 = (move on along the movement policy's path,
    Annotate, Collect) (``learnt_perception``).
    """

    def __init__(self, variant: Variant, movement_policy: MovementPolicy | None = None):
        if variant.fixed_movement and movement_policy is None:
            raise ValueError(f"variant {variant.name!r} needs a movement policy (e.g. a baseline's path)")
        self.variant = variant
        self.movement_policy = movement_policy
        self.threshold = ThresholdPerception() if variant.threshold_perception else None

    @property
    def n_actions(self) -> int:
        if self.variant.fixed_movement:
            return 3
        if self.variant.threshold_perception or self.variant.explore_pretrain:
            return len(MOVEMENT_ACTIONS)
        return NUM_ACTIONS if self.variant.allow_collect else NUM_ACTIONS - 1

    def reset(self, observation: dict, info: dict) -> None:
        if self.threshold is not None:
            self.threshold.reset()
        if self.movement_policy is not None:
            self.movement_policy.reset(observation, info)

    def env_action(self, policy_action: int, observation: dict) -> int:
        """The environment action for ``policy_action`` taken on ``observation``."""
        a = int(policy_action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"policy action {a} outside 0..{self.n_actions - 1} for {self.variant.name!r}")
        if self.variant.fixed_movement:
            if a > 0:
                return (ANNOTATE, COLLECT)[a - 1]
            return next_movement(self.movement_policy, observation)  # type: ignore[arg-type]
        return a

    def follow_up(self, env_action: int, observation: dict) -> int | None:
        """A perception action to take right after ``env_action`` (the threshold rule), or None."""
        if self.threshold is None or env_action not in MOVEMENT_ACTIONS:
            return None
        return self.threshold.choose(observation)


def _add_terms(total: dict, info: dict) -> None:
    for k, v in info.get("reward_terms", {}).items():
        total[k] = total.get(k, 0.0) + float(v)


class AdaptedActions(gym.Wrapper):
    """The environment as a variant's policy sees it: its action space, its action mapping.

    A threshold follow-up is a second env step inside one policy step; its reward is added and its
    reward terms are summed into the returned ``info["reward_terms"]``.
    """

    def __init__(self, env: gym.Env, adapter: ActionAdapter):
        super().__init__(env)
        self.adapter = adapter
        self.action_space = gym.spaces.Discrete(adapter.n_actions)
        self._obs: dict | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.adapter.reset(obs, info)
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        env_action = self.adapter.env_action(int(action), self._obs)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        follow = None if (terminated or truncated) else self.adapter.follow_up(env_action, obs)
        if follow is not None:
            terms: dict = {}
            _add_terms(terms, info)
            obs, reward2, terminated, truncated, info = self.env.step(follow)
            _add_terms(terms, info)
            reward = float(reward) + float(reward2)
            info = {**info, "reward_terms": terms}
        self._obs = obs
        return obs, reward, terminated, truncated, info
