"""stable-baselines3 on our environments, at the paper's SAC settings (Table 2)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from backend.envs import TaskEnv


class GymAdapter(gym.Env):  # type: ignore[misc]
    """Our TaskEnv as a gymnasium.Env for stable-baselines3."""

    def __init__(self, env: TaskEnv) -> None:
        self.env = env
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (env.obs_dim,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (env.act_dim,), np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict[str, Any]]:
        return self.env.reset(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        r = self.env.step(action)
        return r.obs, r.reward, r.terminated, r.truncated, {"success": r.success}


def paper_sac(env: gym.Env, random_steps: int, seed: int, device: str) -> Any:
    """SB3's SAC with the settings our SAC uses: 3x256 networks, batch 512, lr 3e-4, initial
    temperature 0.1 (learned), tau 0.005, target update every 2 steps, one update per step."""
    from stable_baselines3 import SAC

    return SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=1_000_000,
        learning_starts=random_steps,
        batch_size=512,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto_0.1",
        target_update_interval=2,
        policy_kwargs={"net_arch": [256, 256, 256]},
        device=device,
        seed=seed,
    )
