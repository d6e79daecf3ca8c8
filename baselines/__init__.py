"""The paper's pre-specified baselines (Nilsson et al., AAAI 2021, section 3.1), each an evl-bench agent plugin.

Each agent composes a movement policy with a perception strategy (``perception="threshold"``,
``"random"`` or an acquisition function: ``"entropy"``, ``"least-confidence"``, ``"margin"``, ``"bald"``,
``"coreset"``); see baselines/perception.py, baselines/acquisition.py and docs/baselines.md.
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


def bounce_entropy(**options) -> BounceAgent:
    """Bounce, annotating views of high mean softmax entropy."""
    return BounceAgent(perception="entropy", **options)


def bounce_least_confidence(**options) -> BounceAgent:
    """Bounce, annotating views of low mean max-probability."""
    return BounceAgent(perception="least-confidence", **options)


def bounce_margin(**options) -> BounceAgent:
    """Bounce, annotating views of small mean margin between the two likeliest classes."""
    return BounceAgent(perception="margin", **options)


def bounce_bald(**options) -> BounceAgent:
    """Bounce, annotating views of high Monte-Carlo-dropout mutual information."""
    return BounceAgent(perception="bald", **options)


def bounce_coreset(**options) -> BounceAgent:
    """Bounce, annotating views far from every annotated view (a core-set step)."""
    return BounceAgent(perception="coreset", **options)


def frontier_entropy(**options) -> FrontierAgent:
    """Frontier exploration, annotating views of high mean softmax entropy."""
    return FrontierAgent(perception="entropy", **options)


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
