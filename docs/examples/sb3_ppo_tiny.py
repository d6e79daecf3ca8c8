"""Train Stable-Baselines3's PPO on the tiny SB3-sized task, then run the trained policy in a plain
Gymnasium loop on a val episode.

.venv/bin/python docs/examples/sb3_ppo_tiny.py        # 256 training steps (8 PPO updates)
.venv/bin/python docs/examples/sb3_ppo_tiny.py 32     # one rollout and update: about 2 minutes on 2 cores

``evl/TinySB3FixedSteps-v0`` has 48x48 images, which SB3's image CNN (NatureCNN, 36 px at least)
takes; ``MultiInputPolicy`` runs it on ``image`` and flattens the label maps and the bump sensor.
The observation has no step counter and an episode ends truncated at its 16th step, so PPO
bootstraps the value there.
"""

import sys
import time

import gymnasium
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env

import evl_bench  # noqa: F401  (registers the evl/ ids with Gymnasium)

TASK = "evl/TinySB3FixedSteps-v0"
steps = int(sys.argv[1]) if len(sys.argv) > 1 else 256

env = gymnasium.make(TASK)
check_env(env.unwrapped)  # SB3's own checks of the spaces, reset and step
t0 = time.perf_counter()
model = PPO("MultiInputPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
model.learn(total_timesteps=steps)
print(f"trained {model.num_timesteps} steps in {time.perf_counter() - t0:.0f} s")

obs, info = env.reset(options={"split": "val", "episode": 0})
print(f"val episode {info['episode']}: house {info['house_seed']}, start {info['start_index']}")
done = False
while not done:
    action, _ = model.predict(obs, deterministic=True)  # a 0-d numpy array, as the action space allows
    obs, reward, terminated, truncated, info = env.step(action)
    done = terminated or truncated
summary = info["episode_summary"]
print(
    f"{summary.n_steps} steps ({'truncated' if truncated else 'terminated'}), {summary.n_annotations} "
    f"annotations, {summary.n_collects} collects, final mIoU {summary.metrics['miou']:.3f}"
)
env.close()
