"""The paper's pre-specified baselines (Nilsson et al., AAAI 2021, section 3.1), each an evl-bench agent plugin.

Each agent composes a movement policy with a perception strategy (``perception="threshold"`` or
``"random"``); see baselines/perception.py and docs/baselines.md.
"""

from baselines.bounce import BounceAgent
from baselines.frontier import FrontierAgent
from baselines.perception import PERCEPTION_STRATEGIES, BaselineAgent
from baselines.random_agent import RandomAgent
from baselines.rotate import RotateAgent
from baselines.space_filler import SpaceFillerAgent

BASELINES = {
    cls.base_name: cls for cls in (RandomAgent, RotateAgent, BounceAgent, FrontierAgent, SpaceFillerAgent)
}


def bounce_random_perception(**options) -> BounceAgent:
    """Bounce with the random perception strategy (paper Table 5)."""
    return BounceAgent(perception="random", **options)


def space_filler_random_perception(**options) -> SpaceFillerAgent:
    """Space filler with the random perception strategy (paper Table 4)."""
    return SpaceFillerAgent(perception="random", **options)


__all__ = [
    "BASELINES",
    "PERCEPTION_STRATEGIES",
    "BaselineAgent",
    "BounceAgent",
    "FrontierAgent",
    "RandomAgent",
    "RotateAgent",
    "SpaceFillerAgent",
]
