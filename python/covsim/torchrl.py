"""TorchRL over ``CoverageVecEnv``: ``CoverageTorchEnv``, an ``EnvBase``
with ``batch_size = (B,)`` and the agents as a group, in TorchRL's
multi-agent layout (as its ``PettingZooWrapper`` and VMAS's wrapper lay
them out):

- ``("agents", "observation")`` ``(B, N, D)`` float32, bounded as the
  observation space; ``"state"`` ``(B, S)`` (centralised critics, MAPPO);
- ``("agents", "action")`` ``(B, N, 5)`` in ``[-1, 1]``;
- ``("agents", "reward")`` ``(B, N, 1)``;
- ``"done"``, ``"terminated"`` (full coverage), ``"truncated"`` (the
  episode's length) ``(B, 1)``; ``"t"``, ``"error_norm"`` ``(B, 1)`` and
  ``("agents", "mode")`` ``(B, N)`` (codes into ``covsim.MODES``).

The Rust batch resets a finished sub-environment as soon as its episode
ends; this wrapper hands TorchRL the last observation in ``"next"`` and the
new episode's first one at the partial reset TorchRL asks for next (its
``"_reset"`` mask), so rollouts with ``break_when_any_done=False`` and
collectors see the usual semantics.

>>> from covsim.env import CoverageVecEnv
>>> from covsim.torchrl import CoverageTorchEnv
>>> env = CoverageTorchEnv(CoverageVecEnv("scenes/quick.toml", num_envs=4, max_steps=200, seed=0))
>>> env.rollout(10).batch_size
torch.Size([4, 10])

A single ``CoverageEnv`` also wraps with TorchRL's own
``PettingZooWrapper(env=CoverageEnv(...), use_mask=False)``, and, since it
pickles, runs in TorchRL's ``ParallelEnv`` processes.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError("covsim.torchrl needs torchrl: pip install torchrl") from e

__all__ = ["CoverageTorchEnv"]


class CoverageTorchEnv(EnvBase):
    """A ``CoverageVecEnv`` as a TorchRL ``EnvBase`` (see the module's
    documentation). ``env.vec`` is the ``CoverageVecEnv``."""

    def __init__(self, vec, device: str = "cpu") -> None:
        b, n = vec.num_envs, vec.n_agents
        super().__init__(device=device, batch_size=torch.Size([b]))
        self.vec = vec
        self._b, self._n = b, n
        box = vec.single_observation_space
        sbox = vec.state_space
        f32 = torch.float32
        self.observation_spec = Composite(
            agents=Composite(
                observation=Bounded(
                    low=torch.as_tensor(np.broadcast_to(box.low, (b, n) + box.shape).copy()),
                    high=torch.as_tensor(np.broadcast_to(box.high, (b, n) + box.shape).copy()),
                    shape=(b, n) + box.shape,
                    dtype=f32,
                    device=device,
                ),
                mode=Unbounded(shape=(b, n), dtype=torch.int64, device=device),
                shape=(b, n),
            ),
            state=Bounded(
                low=torch.as_tensor(np.broadcast_to(sbox.low, (b,) + sbox.shape).copy()),
                high=torch.as_tensor(np.broadcast_to(sbox.high, (b,) + sbox.shape).copy()),
                shape=(b,) + sbox.shape,
                dtype=f32,
                device=device,
            ),
            t=Unbounded(shape=(b, 1), dtype=torch.float64, device=device),
            error_norm=Unbounded(shape=(b, 1), dtype=torch.float64, device=device),
            shape=(b,),
        )
        self.action_spec = Composite(
            agents=Composite(
                action=Bounded(low=-1.0, high=1.0, shape=(b, n, 5), dtype=f32, device=device),
                shape=(b, n),
            ),
            shape=(b,),
        )
        self.reward_spec = Composite(
            agents=Composite(reward=Unbounded(shape=(b, n, 1), dtype=f32, device=device), shape=(b, n)),
            shape=(b,),
        )
        flag = lambda: Categorical(n=2, shape=(b, 1), dtype=torch.bool, device=device)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(b,))
        self._pending: Optional[np.ndarray] = None  # new episodes' first observations
        self._pending_mask = np.zeros(b, dtype=bool)
        self._seed: Optional[int] = vec.seed

    def _out(self, obs, mode, t, err, done=None, term=None, trunc=None, reward=None) -> TensorDict:
        b, n = self._b, self._n
        d = {
            "agents": TensorDict(
                {
                    "observation": torch.as_tensor(obs, device=self.device),
                    "mode": torch.as_tensor(np.asarray(mode, dtype=np.int64), device=self.device),
                },
                batch_size=(b, n),
                device=self.device,
            ),
            "state": torch.as_tensor(self.vec.state(), device=self.device),
            "t": torch.as_tensor(np.asarray(t, dtype=np.float64).reshape(b, 1), device=self.device),
            "error_norm": torch.as_tensor(np.asarray(err, dtype=np.float64).reshape(b, 1), device=self.device),
        }
        if reward is not None:
            d["agents"]["reward"] = torch.as_tensor(reward.astype(np.float32)[..., None], device=self.device)
            d["done"] = torch.as_tensor(done.reshape(b, 1), device=self.device)
            d["terminated"] = torch.as_tensor(term.reshape(b, 1), device=self.device)
            d["truncated"] = torch.as_tensor(trunc.reshape(b, 1), device=self.device)
        else:
            z = torch.zeros((b, 1), dtype=torch.bool, device=self.device)
            d["done"], d["terminated"], d["truncated"] = z, z.clone(), z.clone()
        return TensorDict(d, batch_size=(b,), device=self.device)

    def _now(self):
        sims = self.vec.sims
        return (
            np.stack([s.agents["mode"] for s in sims]),
            np.array([s.t for s in sims]),
            np.array([s.error_norm for s in sims]),
        )

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1).cpu().numpy().astype(bool)
        if mask is not None and self._pending is not None and not np.any(mask & ~self._pending_mask):
            # The Rust batch reset these when their episodes ended.
            obs = self._last_obs.copy()
            obs[self._pending_mask] = self._pending[self._pending_mask]
            self._pending_mask &= ~mask
            if not self._pending_mask.any():
                self._pending = None
        else:
            seed, self._seed = self._seed, None
            obs = self.vec.reset(seed=seed)
            self._pending, self._pending_mask[:] = None, False
        self._last_obs = obs
        mode, t, err = self._now()
        return self._out(obs, mode, t, err)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        act = tensordict["agents", "action"].detach().cpu().numpy().astype(np.float64)
        obs, rew, term, trunc, info = self.vec.step(act)
        done = term | trunc
        final = info["final_obs"]
        shown = obs
        if final is not None:
            shown = obs.copy()
            shown[done] = final[done]
            self._pending = obs
            self._pending_mask = done.copy()
        self._last_obs = obs
        return self._out(shown, info["mode"], info["t"], info["error_norm"], done, term, trunc, rew)

    def _set_seed(self, seed: Optional[int]) -> None:
        self._seed = seed
