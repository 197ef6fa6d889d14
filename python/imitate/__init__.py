"""imitate: multi-modal adversarial imitation learning (Ess-InfoGAIL, InfoGAIL,
GAIL and relatives) with a Rust core.

    import imitate
    demos = imitate.Demos.from_arrays(obs, actions, episode_starts, labels)
    run = imitate.train("ess-infogail", env=MyGymEnv(), demos=demos, env_steps=200_000)
    policy = run.policy()              # policy.act(obs, code) -> action in [-1, 1]
    module = policy.to_torch()         # a torch.nn.Module with the same outputs
"""

from ._imitate import ImitateError
from .demos import Demos, load_demos
from .envs import ImitateEnv, env_names, make, make_vec
from .policy import Policy
from .training import Run, default_config, methods, resume, train

__all__ = [
    "Demos",
    "ImitateEnv",
    "ImitateError",
    "Policy",
    "Run",
    "default_config",
    "env_names",
    "load_demos",
    "make",
    "make_vec",
    "methods",
    "resume",
    "train",
]
