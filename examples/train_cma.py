"""Train a fleet policy with CMA-ES on the vector env: each candidate flies one fleet (needs mjquad[learn]).

    python examples/train_cma.py [GENERATIONS] [SECONDS]

The library: pycma (``cma``), the reference implementation of CMA-ES, a standard for direct policy
search with few parameters. Why it: pure Python on numpy, installs in seconds from PyPI, and its
ask/tell loop maps one population onto one ``gymnasium.make_vec`` batch (no deep-learning stack,
no GPU). The policy: each vehicle flies to the mean of the positions its network delivered (the
leader holds its start), through a cascaded law with six gains (position and climb PD, attitude P,
rate D); CMA-ES searches their logarithms. The fitness is the episode's return (minus the
integrated consensus error, minus the crash penalty), the 16 candidates of a generation flown as
16 fleets of one vector env. Each line: generation, best and mean return.
"""

import sys

import cma
import gymnasium as gym
import numpy as np

import mjquad.envs

G = 9.8  # gravity of thesis-f [m/s^2]
INERTIA = np.array([0.007, 0.007, 0.012])  # the Hummingbird's [kg m^2] (mjquad/assets/quadrotor)
X0 = np.log([0.2, 0.6, 1.0, 1.0, 4.0, 2.0])  # kp, kd (x, y), kz, kzd, attitude P, rate D: a timid start
MAX_TILT = 0.35  # rad: the attitude the law asks for at most


def policy(obs: dict, gains: np.ndarray, receivers: np.ndarray, start: np.ndarray, hover: np.ndarray) -> np.ndarray:
    """(B, N, 4) wrenches of B fleets, fleet b with ``gains[b]`` (6,): vectorised over fleets and vehicles."""
    s, nb = obs["state"], obs["neighbours"]
    b, n = s.shape[:2]
    target = np.broadcast_to(start, (b, n, 3)).copy()  # the leader (no in-channel) holds its start
    counts = np.bincount(receivers, minlength=n)
    sums = np.zeros((b, n, 3))
    np.add.at(sums, (slice(None), receivers), nb[..., 0:3])  # each receiver's delivered positions, summed
    has = counts > 0
    target[:, has] = sums[:, has] / counts[has, None]
    kp, kd, kz, kzd, ka, kw = (np.exp(gains)[:, i, None] for i in range(6))
    acc_x = kp * (target[..., 0] - s[..., 0]) - kd * s[..., 6]
    acc_y = kp * (target[..., 1] - s[..., 1]) - kd * s[..., 7]
    acc_z = kz * (target[..., 2] - s[..., 2]) - kzd * s[..., 8]
    phi, theta, psi = s[..., 3], s[..., 4], s[..., 5]
    want_theta = np.clip((acc_x * np.cos(psi) + acc_y * np.sin(psi)) / G, -MAX_TILT, MAX_TILT)
    want_phi = np.clip((acc_x * np.sin(psi) - acc_y * np.cos(psi)) / G, -MAX_TILT, MAX_TILT)
    out = np.empty((b, n, 4))
    out[..., 0] = hover[..., 0] * (1 + acc_z / G) / (np.cos(phi) * np.cos(theta))
    out[..., 1] = INERTIA[0] * (ka * (want_phi - phi) - kw * s[..., 9])
    out[..., 2] = INERTIA[1] * (ka * (want_theta - theta) - kw * s[..., 10])
    out[..., 3] = INERTIA[2] * (-ka * psi - kw * s[..., 11])
    return out


def evaluate(env, population: np.ndarray, receivers: np.ndarray) -> np.ndarray:
    """One episode of every candidate (a fleet each): its return."""
    obs, info = env.reset(seed=0)
    start, hover = obs["state"][0, 0, 0:3].copy(), info["hover"]
    box, total = env.action_space, np.zeros(env.num_envs)
    done = np.zeros(env.num_envs, dtype=bool)
    while not done.all():
        a = np.clip(np.nan_to_num(policy(obs, population, receivers, start, hover)), box.low, box.high)
        obs, reward, terminated, truncated, info = env.step(a)
        total += np.where(done, 0.0, reward)  # a fleet's return ends with its episode
        done |= terminated | truncated
    return total


def main(generations: int = 12, seconds: float = 10.0) -> list[float]:
    popsize = 16
    env = gym.make_vec(mjquad.envs.ENV_ID, num_envs=popsize, vectorization_mode="vector_entry_point",
                       scenario="thesis-f", ticks=20, overrides={"duration": seconds})
    from mjquad.scenario.config import build_topology, preset

    receivers = build_topology(preset("thesis-f").topology).receivers
    es = cma.CMAEvolutionStrategy(X0, 0.5, {"popsize": popsize, "seed": 1, "verbose": -9})
    best = []
    for g in range(generations):
        population = np.array(es.ask())
        returns = evaluate(env, population, receivers)
        es.tell(list(population), list(-returns))  # CMA-ES minimises
        best.append(float(returns.max()))
        print(f"generation {g + 1:2d}: best return {returns.max():9.3f}, mean {returns.mean():9.3f}")
    gains = np.exp(es.result.xbest)
    print("gains kp kd kz kzd ka kw: " + " ".join(f"{x:.3g}" for x in gains))
    start_return = evaluate(env, np.repeat(X0[None], popsize, axis=0), receivers)[0]
    trained_return = evaluate(env, np.repeat(es.result.xbest[None], popsize, axis=0), receivers)[0]
    print(f"return of the starting gains {start_return:.3f}, of the trained gains {trained_return:.3f}")
    return best


if __name__ == "__main__":
    main(*(int(sys.argv[1]),) if len(sys.argv) > 1 else (), *(float(sys.argv[2]),) if len(sys.argv) > 2 else ())
