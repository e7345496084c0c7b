"""stable-baselines3 over ``CoverageVecEnv``: every agent of every
sub-environment is one slot of an SB3 ``VecEnv`` (as SuperSuit's
``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` flatten them), so
one shared policy acts for all ``B·N`` of them.

>>> from covsim.env import CoverageVecEnv
>>> venv = CoverageVecEnv("scenes/quick.toml", num_envs=8, controller="residual",
...                       max_steps=500, seed=0).to_sb3()
>>> from stable_baselines3 import PPO
>>> model = PPO("MlpPolicy", venv)            # doctest: +SKIP

Slot ``b·N + i`` is agent ``uav_i`` of sub-environment ``b``. When a
sub-environment's episode ends, all its ``N`` slots are done at once; their
``infos`` carry ``terminal_observation`` and ``TimeLimit.truncated`` (SB3's
keys), and the observation returned is the new episode's. Rewards are
float32. ``VecMonitor`` gives episode returns per slot.
"""

from __future__ import annotations

from typing import Any, List, Optional, Sequence

import numpy as np

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError("covsim.sb3 needs stable-baselines3: pip install stable-baselines3") from e

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """A ``CoverageVecEnv`` as an SB3 ``VecEnv`` of ``B·N`` slots (see the
    module's documentation). ``venv.env`` is the ``CoverageVecEnv``."""

    def __init__(self, env) -> None:
        self.env = env
        self.b, self.n = env.num_envs, env.n_agents
        super().__init__(self.b * self.n, env.single_observation_space, env.single_action_space)
        self._actions: Optional[np.ndarray] = None
        self._reset_seed: Optional[int] = env.seed

    # -- the VecEnv protocol ---------------------------------------------
    def reset(self) -> np.ndarray:
        # SB3's seed(s) stores per-slot seeds; sub-environment b takes slot b·N's.
        seed = self._reset_seed
        if self._seeds and self._seeds[0] is not None:
            seed = int(self._seeds[0])
        self._reset_seed = None
        self._reset_seeds()
        obs = self.env.reset(seed=seed)
        self._reset_options()
        return obs.reshape(self.num_envs, -1)

    def seed(self, seed: Optional[int] = None) -> Sequence[Optional[int]]:
        """Seed the next ``reset``: sub-environment ``b`` gets ``seed + b``."""
        if seed is None:
            return [None] * self.num_envs
        self._seeds = [int(seed) + k // self.n for k in range(self.num_envs)]
        return self._seeds

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        a = self._actions.reshape(self.b, self.n, -1)
        self._actions = None
        obs, rew, term, trunc, info = self.env.step(a)
        final = info["final_obs"]
        dones = np.repeat(term | trunc, self.n)
        infos: List[dict] = [{} for _ in range(self.num_envs)]
        if final is not None:
            for e in np.flatnonzero(term | trunc):
                for i in range(self.n):
                    k = e * self.n + i
                    infos[k]["terminal_observation"] = final[e, i]
                    infos[k]["TimeLimit.truncated"] = bool(trunc[e] and not term[e])
        return (
            obs.reshape(self.num_envs, -1),
            rew.reshape(-1).astype(np.float32),
            dones,
            infos,
        )

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices=None) -> List[Any]:
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> List[Any]:
        out = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [out for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> List[bool]:
        return [False for _ in self._get_indices(indices)]
