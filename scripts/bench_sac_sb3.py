"""Stable-Baselines3's SAC on gymnasium's Reacher-v5 with the networks and
settings of `imitate expert --algo sac` (256x256 ReLU actor and twin critics,
batch 256, one gradient step per env step), THREADS torch threads (default 1);
prints env steps/s of the learning phase. Called by scripts/bench_sac.sh."""

import sys
import time

import gymnasium as gym
import torch
from stable_baselines3 import SAC

steps, starts = int(sys.argv[1]), int(sys.argv[2])
threads = int(sys.argv[3]) if len(sys.argv) > 3 else 1
torch.set_num_threads(threads)
env = gym.make("Reacher-v5")
model = SAC("MlpPolicy", env, learning_starts=starts, batch_size=256, buffer_size=steps,
            policy_kwargs={"net_arch": [256, 256]}, device="cpu", seed=0, verbose=0)
# The random phase first, then time only the steps that learn.
model.learn(total_timesteps=starts)
t = time.time()
model.learn(total_timesteps=steps - starts, reset_num_timesteps=False)
dt = time.time() - t
print(f"sb3 {steps - starts} learning steps, {threads} thread(s), in {dt:.2f} s: {(steps - starts) / dt:.1f} steps/s")
