"""A random and a scripted policy rolled out through both learning APIs (needs mjquad[learn]).

    python examples/learn_rollouts.py [SECONDS]

Gymnasium: one agent commands every vehicle's thrust and body torques (mjquad/Fleet-v0).
PettingZoo: each follower is an agent on its own vehicle; the leader flies the scenario's law.
The scripted policy holds each vehicle level at its height from what it observes (thrust against
gravity and the climb rate, torques against the attitude and the body rates); the random one
samples the action space and falls. Each line: API, policy, return, how the episode ended.
"""

import sys

import gymnasium as gym
import numpy as np

import mjquad.envs

G = 9.8  # gravity [m/s^2] of the scenario (thesis-f)


def level(state: np.ndarray, hover_thrust: float) -> np.ndarray:
    """(..., 4) wrench holding (..., 12) observed states level: thesis order [x y z, phi theta psi, v, rates]."""
    phi, theta = state[..., 3], state[..., 4]
    act = np.empty(state.shape[:-1] + (4,))
    act[..., 0] = (hover_thrust - 2.0 * hover_thrust / G * state[..., 8]) / (np.cos(phi) * np.cos(theta))
    act[..., 1:4] = -0.3 * state[..., 3:6] - 0.05 * state[..., 9:12]
    return act


def gymnasium_episode(policy: str, seconds: float) -> tuple[float, str]:
    env = gym.make(mjquad.envs.ENV_ID, scenario="thesis-f", overrides={"duration": seconds})
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    hover, total = info["hover"][0, 0], 0.0
    box = env.action_space
    while True:
        a = box.sample() if policy == "random" else np.clip(level(obs["state"], hover), box.low, box.high)
        obs, reward, terminated, truncated, info = env.step(a)
        total += reward
        if terminated or truncated:
            return total, info["reason"] or "ran to the end"


def pettingzoo_episode(policy: str, seconds: float) -> tuple[float, str]:
    env = mjquad.envs.parallel_env("thesis-f", overrides={"duration": seconds})
    obs, _ = env.reset(seed=0)
    hover = gym.make(mjquad.envs.ENV_ID, scenario="thesis-f").reset(seed=0)[1]["hover"][0, 0]
    total, reason = 0.0, "ran to the end"
    while env.agents:
        acts = {}
        for agent in env.agents:
            box = env.action_space(agent)
            acts[agent] = box.sample() if policy == "random" else np.clip(level(obs[agent]["state"], hover), box.low, box.high)
        obs, rewards, terms, truncs, infos = env.step(acts)
        total += sum(rewards.values())
        if any(terms.values()):
            reason = next(iter(infos.values()))["reason"]
    return total, reason


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    for api, episode in (("gymnasium", gymnasium_episode), ("pettingzoo", pettingzoo_episode)):
        for policy in ("scripted", "random"):
            total, how = episode(policy, seconds)
            print(f"{api:10s} {policy:8s} return {total:12.2f}  ({how})")
