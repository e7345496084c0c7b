"""A PettingZoo ``ParallelEnv`` of covsim: each UAV is an agent.

``CoverageEnv(scene, controller="none", backend="cpu", t_max=None, patch=5,
effort_weight=0.0, render_mode=None)``. ``scene`` is a path or a
``covsim.Scene``.

Agents ``uav_0 … uav_{N-1}`` (in scene order).

**Actions** ``Box(-1, 1, (5,), float32)``: ``(u, v, w, r, s)`` scaled to the
agent's caps: ``u, v, w`` times ``max_speed`` (the speed is then capped to
``max_speed``, direction kept) and the body rates ``r, s`` times
``max_rate``. The roll rate ``q`` is not an action (0 with
``controller="none"``, the paper's with ``"residual"``).

- ``"none"``: the action is the command. The hybrid automaton still runs
  (modes, waypoints: part of the observation) but its commands are replaced.
- ``"paper"``: the paper's hybrid automaton flies; actions are ignored.
- ``"residual"``: the scaled action is added to the paper's command.

**Observation** (a flat ``Box`` of float32; ``env.obs_slices`` names the
parts), per agent:

- ``position``: ``(p - D.min) / (D.max - D.min)``, in ``[0, 1]``;
- ``attitude``: ``(Φ, Θ, Ψ)``, rad;
- ``mode``: one-hot over ``covsim.MODES`` (local, global, scan, hold);
- ``terms``: ``ê, a0 … a5`` (eq. 12, 15–21; ``a1..a5`` are 0 where the
  automaton skipped them, outside local mode);
- ``neighbours``: for the ``max_neighbours`` nearest others (default all),
  nearest first, the relative position in the agent's body frame divided by
  its range ``R``, and a flag that is 1 within ``R``; zero rows pad;
- ``patch``: ``patch³`` samples of ``min(Q, C*)/C*`` on a cube of half-side
  ``R`` around the agent, in its body frame (``Simulation.patches``); 1
  outside the domain.

**Reward**: the team's ``-ΔE/E0`` over the step (the same for every agent),
minus ``effort_weight`` times the agent's effort over the step
(``∫ |u|+|v|+|w|+|r|+|s| dt``).

**Episodes** end with every agent terminated at full coverage
(``E/E0 ≤ time.stop_error``) or truncated at ``t_max`` (default the
scene's ``time.t_max``).

``reset(seed=…)`` perturbs the start poses as a sweep's ``[perturb]``
does: each position by a normal offset of ``position_sigma`` metres per
axis, each yaw by ``yaw_sigma_deg`` degrees, kept inside the domain and out
of contact (``r_i + r_j + 0.1`` m); ``reset(options={"perturb": False})``
starts from the scene's own poses. ``render()`` returns the slice render
of ``Q`` at the agents' mean height as an RGB array.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(
        "covsim.env needs pettingzoo and gymnasium: pip install 'covsim[env]'"
    ) from e

from . import MODES, Scene, Simulation

CONTROLLERS = ("none", "paper", "residual")

#: Clearance kept between perturbed bodies, m (the contact filter's).
CONTACT_CLEARANCE = 0.1


class CoverageEnv(ParallelEnv):
    """Energy-aware 3-D dynamic coverage as a PettingZoo ``ParallelEnv``
    (see the module's documentation for spaces, reward and episodes)."""

    metadata = {
        "render_modes": ["rgb_array"],
        "name": "covsim_coverage_v0",
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scene: Union[str, "Scene", Any],
        controller: str = "none",
        backend: str = "cpu",
        t_max: Optional[float] = None,
        patch: int = 5,
        effort_weight: float = 0.0,
        render_mode: Optional[str] = None,
        *,
        position_sigma: float = 1.0,
        yaw_sigma_deg: float = 10.0,
        max_neighbours: Optional[int] = None,
    ) -> None:
        if controller not in CONTROLLERS:
            raise ValueError(
                f"controller: expected one of {', '.join(CONTROLLERS)}, got {controller!r}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        if not (isinstance(patch, (int, np.integer)) and 1 <= patch <= 16):
            raise ValueError(f"patch: expected an integer in 1..16, got {patch!r}")
        if not np.isfinite(effort_weight) or effort_weight < 0:
            raise ValueError(f"effort_weight: expected a non-negative number, got {effort_weight!r}")
        for name, v in (("position_sigma", position_sigma), ("yaw_sigma_deg", yaw_sigma_deg)):
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name}: expected a non-negative number, got {v!r}")
        self.base_scene: Scene = scene if isinstance(scene, Scene) else Scene.from_file(scene)
        if t_max is not None and not (np.isfinite(t_max) and t_max > 0):
            raise ValueError(f"t_max: expected a positive number of seconds, got {t_max!r}")
        self.controller = controller
        self.backend = backend
        self.t_max = float(t_max) if t_max is not None else self.base_scene.t_max
        self.patch = int(patch)
        self.effort_weight = float(effort_weight)
        self.render_mode = render_mode
        self.position_sigma = float(position_sigma)
        self.yaw_sigma_deg = float(yaw_sigma_deg)

        sc = self.base_scene.to_dict()
        self._params = sc["agents"]
        n = len(self._params)
        self.possible_agents: List[str] = [f"uav_{i}" for i in range(n)]
        self.agents: List[str] = []
        k = n - 1 if max_neighbours is None else int(max_neighbours)
        if not 0 <= k:
            raise ValueError(f"max_neighbours: expected a non-negative integer, got {max_neighbours!r}")
        self.max_neighbours = min(k, n - 1)
        self._lo = np.asarray(sc["domain"]["min"], dtype=np.float64)
        self._hi = np.asarray(sc["domain"]["max"], dtype=np.float64)
        self._range = np.array([a["range"] for a in self._params])
        self._radius = np.array([a["body_radius"] for a in self._params])
        self._max_speed = np.array([a["max_speed"] for a in self._params])
        self._max_rate = np.array([a["max_rate"] for a in self._params])

        sizes = [
            ("position", 3),
            ("attitude", 3),
            ("mode", len(MODES)),
            ("terms", 7),
            ("neighbours", 4 * self.max_neighbours),
            ("patch", self.patch**3),
        ]
        self.obs_slices: Dict[str, slice] = {}
        at = 0
        for name, size in sizes:
            self.obs_slices[name] = slice(at, at + size)
            at += size
        low = np.full(at, -np.inf, dtype=np.float32)
        high = np.full(at, np.inf, dtype=np.float32)
        for name in ("position", "mode", "patch"):
            low[self.obs_slices[name]] = 0.0
            high[self.obs_slices[name]] = 1.0
        self._obs_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self._act_spaces = {
            a: spaces.Box(low=-1.0, high=1.0, shape=(5,), dtype=np.float32)
            for a in self.possible_agents
        }
        self._obs_spaces = {a: self._obs_space for a in self.possible_agents}

        self.sim: Optional[Simulation] = None
        #: ``(N, 6)``: the body commands ``u v w q r s`` applied over the last step.
        self.last_commands = np.zeros((n, 6))
        self._rng: Optional[np.random.Generator] = None
        self._stopped: Optional[str] = None

    # -- spaces ---------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object for every call (PettingZoo's API test checks it)."""
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object for every call, one per agent (seeded apart)."""
        return self._act_spaces[agent]

    # -- episodes -------------------------------------------------------
    def reset(
        self, seed: Optional[int] = None, options: Optional[dict] = None
    ) -> Tuple[Dict[str, np.ndarray], Dict[str, dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        elif self._rng is None:
            self._rng = np.random.default_rng()
        perturb = True if options is None else bool(options.get("perturb", True))
        scene = self._perturbed_scene() if perturb else self.base_scene
        self.sim = Simulation(scene, backend=self.backend)
        self.sim.t_max = self.t_max
        self._stopped = self.sim.decide()
        self.last_commands = np.zeros((len(self.possible_agents), 6))
        self.agents = self.possible_agents[:]
        return self._observations(), self._infos()

    def step(
        self, actions: Dict[str, Any]
    ) -> Tuple[
        Dict[str, np.ndarray],
        Dict[str, float],
        Dict[str, bool],
        Dict[str, bool],
        Dict[str, dict],
    ]:
        if self.sim is None:
            raise RuntimeError("step() before reset()")
        if not self.agents:
            return {}, {}, {}, {}, {}
        sim = self.sim
        n = len(self.possible_agents)
        e_before = sim.error
        effort_before = sim.agents["effort"]
        if self._stopped is None:
            if self.controller != "paper":
                sim.override_commands(self._commands(actions, n))
            self.last_commands = sim.agents["command"]
            sim.advance()
            self._stopped = sim.decide()
        e0 = sim.e0 if sim.e0 > 0 else 1.0
        team = (e_before - sim.error) / e0
        effort = sim.agents["effort"] - effort_before
        done_full = self._stopped == "full_coverage"
        done_time = self._stopped is not None and not done_full
        obs = self._observations()
        infos = self._infos()
        rewards = {
            a: float(team - self.effort_weight * effort[i])
            for i, a in enumerate(self.possible_agents)
        }
        terms = {a: done_full for a in self.possible_agents}
        truncs = {a: done_time for a in self.possible_agents}
        if done_full or done_time:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode is None:
            import warnings

            warnings.warn("render() without render_mode='rgb_array' returns None")
            return None
        if self.sim is None:
            raise RuntimeError("render() before reset()")
        return self.sim.render_slice(axis="z")

    def close(self) -> None:
        self.sim = None

    # -- internals ------------------------------------------------------
    def _commands(self, actions: Dict[str, Any], n: int) -> np.ndarray:
        """The ``(N, 6)`` commands of this step from the actions (missing: 0)."""
        act = np.zeros((n, 5))
        for i, a in enumerate(self.possible_agents):
            if a in actions and actions[a] is not None:
                x = np.asarray(actions[a], dtype=np.float64).reshape(-1)
                if x.shape != (5,) or not np.all(np.isfinite(x)):
                    raise ValueError(f"action of {a}: expected 5 finite numbers, got {actions[a]!r}")
                act[i] = np.clip(x, -1.0, 1.0)
        cmd = np.zeros((n, 6))
        cmd[:, 0:3] = act[:, 0:3] * self._max_speed[:, None]
        cmd[:, 4:6] = act[:, 3:5] * self._max_rate[:, None]
        if self.controller == "residual":
            cmd += self.sim.agents["command"]
        return cmd

    def _observations(self) -> Dict[str, np.ndarray]:
        sim = self.sim
        ag = sim.agents
        n = len(self.possible_agents)
        p = ag["position"]
        obs = np.zeros((n, self._obs_space.shape[0]), dtype=np.float64)
        sl = self.obs_slices
        obs[:, sl["position"]] = np.clip((p - self._lo) / (self._hi - self._lo), 0.0, 1.0)
        obs[:, sl["attitude"]] = ag["attitude"]
        obs[np.arange(n), sl["mode"].start + ag["mode"].astype(np.int64)] = 1.0
        obs[:, sl["terms"]] = sim.local_terms()
        k = self.max_neighbours
        if k > 0:
            rot = sim.rotations()  # body -> world
            d = p[None, :, :] - p[:, None, :]  # d[i, j] = p_j - p_i
            dist = np.linalg.norm(d, axis=2)
            np.fill_diagonal(dist, np.inf)
            order = np.argsort(dist, axis=1, kind="stable")[:, :k]
            rows = np.arange(n)[:, None]
            near = d[rows, order]  # (n, k, 3), world frame
            body = np.matmul(near, rot) / self._range[:, None, None]  # R^T d, row-wise
            flag = (dist[rows, order] <= self._range[:, None]).astype(np.float64)
            obs[:, sl["neighbours"]] = np.concatenate([body, flag[:, :, None]], axis=2).reshape(n, 4 * k)
        obs[:, sl["patch"]] = sim.patches(self.patch).reshape(n, -1)
        obs32 = obs.astype(np.float32)
        return {a: obs32[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self) -> Dict[str, dict]:
        sim = self.sim
        modes = sim.agents["mode"]
        return {
            a: {"t": sim.t, "error_norm": sim.error_norm, "mode": MODES[int(modes[i])]}
            for i, a in enumerate(self.possible_agents)
        }

    def _perturbed_scene(self) -> Scene:
        """The base scene with start positions and yaws perturbed (see the
        module's documentation); the base scene when no draw keeps the
        bodies apart."""
        if self.position_sigma == 0 and self.yaw_sigma_deg == 0:
            return self.base_scene
        rng = self._rng
        base = np.array([a["position"] for a in self._params])
        n = len(base)
        # Degrees as the file writes them (no round trip through radians).
        atts = [
            [float(x) for x in (self.base_scene.get(f"agents.{i + 1}.attitude_deg") or [0.0, 0.0, 0.0])]
            for i in range(n)
        ]
        yaw = np.array([a[2] for a in atts])
        for _ in range(20):
            pos = base.copy()
            ok = True
            for i in range(n):
                for _try in range(100):
                    cand = np.clip(base[i] + rng.normal(0.0, self.position_sigma, 3), self._lo, self._hi)
                    others = np.delete(pos, i, axis=0)
                    gaps = np.linalg.norm(others - cand, axis=1) - (
                        self._radius[i] + np.delete(self._radius, i) + CONTACT_CLEARANCE
                    )
                    if n == 1 or gaps.min() > 0:
                        pos[i] = cand
                        break
                else:
                    ok = False
                    break
            if ok:
                break
        else:
            pos = base
        new_yaw = (yaw + rng.normal(0.0, self.yaw_sigma_deg, n) + 180.0) % 360.0 - 180.0
        overrides: Dict[str, Any] = {}
        for i in range(n):
            # Dotted keys number agents from 1 (uav_0 is agents.1).
            overrides[f"agents.{i + 1}.position"] = [float(x) for x in pos[i]]
            overrides[f"agents.{i + 1}.attitude_deg"] = [atts[i][0], atts[i][1], float(new_yaw[i])]
        return self.base_scene.with_overrides(overrides)
