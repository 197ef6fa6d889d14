"""Trained policies: act from numpy, or hand the network to PyTorch."""

from __future__ import annotations

import json
import os

import numpy as np

from . import _imitate

__all__ = ["Policy"]


class Policy:
    """The policy of a run's checkpoint: ``act(obs, code)`` gives the action of
    behaviour code ``code`` in ``[-1, 1]`` (the mean, as the evaluation uses)."""

    def __init__(self, core: "_imitate.PolicyCore"):
        self._core = core
        self.info: dict = json.loads(core.info_json())
        self.obs_dim: int = self.info["obs_dim"]
        self.act_dim: int = self.info["act_dim"]
        self.num_codes: int = self.info["num_codes"]

    @classmethod
    def load(cls, run_dir: str | os.PathLike, checkpoint: str = "final") -> "Policy":
        return cls(_imitate.PolicyCore.load(os.fspath(run_dir), checkpoint))

    def act(self, obs, code=0, deterministic: bool = True, seed: int = 0) -> np.ndarray:
        """Actions for ``obs [obs_dim]`` or ``[n, obs_dim]`` and an int code (or one per row)."""
        o = np.asarray(obs, dtype=np.float32)
        single = o.ndim == 1
        o = o.reshape(-1, self.obs_dim) if o.size % self.obs_dim == 0 else o
        if o.ndim != 2 or o.shape[1] != self.obs_dim:
            raise ValueError(f"obs: expected [n, {self.obs_dim}], got {np.shape(obs)}")
        n = o.shape[0]
        c = np.broadcast_to(np.asarray(code, dtype=np.int64), (n,))
        out = self._core.act(np.ascontiguousarray(o).tobytes(), np.ascontiguousarray(c).tobytes(),
                             n, deterministic, seed)
        a = np.frombuffer(out, dtype=np.float32).reshape(n, self.act_dim).copy()
        return a[0] if single else a

    def state_dict(self) -> dict[str, np.ndarray]:
        """The weights as numpy arrays, named as in the run's checkpoint
        (``policy.{l}.weight`` is ``[in, out]``)."""
        return {k: np.frombuffer(b, dtype=np.float32).reshape(shape).copy()
                for k, (b, shape) in self._core.tensors().items()}

    def to_torch(self):
        """The policy as a ``torch.nn.Module``: ``module(obs, code) -> action``,
        the same outputs as :meth:`act` (torch is an optional dependency)."""
        import torch  # pip install "imitate[torch]"

        return _torch_module(torch, self.info, self.state_dict())


def _torch_module(torch, info: dict, sd: dict[str, np.ndarray]):
    nn = torch.nn
    acts = {"tanh": nn.Tanh, "relu": nn.ReLU, "identity": nn.Identity}

    class ImitatePolicy(nn.Module):
        """Mean action of imitate's Gaussian policy: input ``[obs, one_hot(code), 0 (ε)]``."""

        def __init__(self):
            super().__init__()
            self.num_codes, self.eps_dim = info["num_codes"], info["eps_dim"]
            widths = [info["obs_dim"] + self.num_codes + self.eps_dim, *info["hidden"], info["act_dim"]]
            layers = []
            for i in range(len(widths) - 1):
                layers.append(nn.Linear(widths[i], widths[i + 1]))
                if i < len(widths) - 2:
                    layers.append(acts[info["activation"]]())
            self.net = nn.Sequential(*layers)
            self.squash = info["squash"]

        def forward(self, obs, code=None):
            if hasattr(self, "input_mean"):
                # The run's fixed observation standardisation (``obs_norm``).
                obs = ((obs - self.input_mean) * self.input_inv_std).clamp(-self.clip, self.clip)
            parts = [obs]
            if self.num_codes:
                if code is None:
                    raise ValueError("this policy takes a behaviour code")
                code = torch.as_tensor(code, device=obs.device).long().expand(obs.shape[0])
                parts.append(nn.functional.one_hot(code, self.num_codes).to(obs.dtype))
            if self.eps_dim:
                parts.append(obs.new_zeros(obs.shape[0], self.eps_dim))
            u = self.net(torch.cat(parts, dim=-1))
            return torch.tanh(u) if self.squash == "tanh" else u.clamp(-1.0, 1.0)

    m = ImitatePolicy()
    linear = [l for l in m.net if isinstance(l, nn.Linear)]
    with torch.no_grad():
        for i, lin in enumerate(linear):
            lin.weight.copy_(torch.from_numpy(sd[f"policy.{i}.weight"].T.copy()))
            lin.bias.copy_(torch.from_numpy(sd[f"policy.{i}.bias"]))
    m.register_buffer("log_std", torch.from_numpy(sd["policy.log_std"]))
    if "policy.input_norm.mean" in sd:
        m.register_buffer("input_mean", torch.from_numpy(sd["policy.input_norm.mean"]))
        m.register_buffer("input_inv_std", torch.from_numpy(sd["policy.input_norm.inv_std"]))
        m.clip = float(info["input_norm_clip"])
    return m.eval()
