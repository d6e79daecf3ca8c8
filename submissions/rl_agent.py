"""The RL agent as a challenge submission: the shipped policy (``rl-full-explore33k-eps5e-3-51k``, the
RL export ranked highest on the FixedSteps-v0 leaderboard), with sampled actions; its records are filed
as ``<policy name>-sampled``.

``scripts/round_submissions.sh`` packs this file with the policy's files (``policy.zip``, ``rl_meta.json``,
``backbone.pt``, copied next to it from ``evl_bench/rl/weights/rl-agent``), so that the submission's
sha256 covers the weights it plays with; the policy's code is evl-bench's own (``evl_bench.rl``).
"""

from __future__ import annotations

from pathlib import Path

from evl_bench.rl.agent import SampledRLAgent


class SubmittedRLAgent(SampledRLAgent):
    def __init__(self) -> None:
        super().__init__(Path(__file__).resolve().parent)
