"""A non-deterministic agent (test plugin): samples from the global numpy generator, which the
runner seeds per episode."""

import numpy as np


class SamplingAgent:
    name = "sampler"
    privileged = frozenset()
    deterministic = False

    def reset(self, observation, info):
        self.seed = info["seed"]

    def act(self, observation):
        return int(np.random.randint(0, 7))
