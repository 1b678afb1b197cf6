"""The vector env: many fleets in one process, each what mjquad/Fleet-v0 gives alone."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mjquad.envs  # noqa: F401 - registers mjquad/Fleet-v0
from mjquad.envs.fleet import FleetEnv
from mjquad.envs.vector import FleetVectorEnv


def _vec(n, scenario="thesis-f", **kw):
    return gym.make_vec("mjquad/Fleet-v0", num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario, **kw)


def _actions(env, rng, steps):
    """Hover with small random torques and thrust changes: the fleets move, none falls."""
    _, info = env.reset(seed=0)
    hover = info["hover"]
    scale = np.array([0.3, 0.004, 0.004, 0.002])
    return [hover + scale * rng.uniform(-1, 1, hover.shape) for _ in range(steps)]


@pytest.mark.parametrize("scenario", ["thesis-f", "thesis-f-realistic"])
def test_each_fleet_of_the_vector_env_is_the_env_alone(scenario):
    """Fleet b under actions a_b flies as FleetEnv seeded with fleet b's draw does under a_b, bit for bit
    (thesis-f-realistic: sensor noise, wind and rotor lag, so the seeds matter)."""
    vec = _vec(3, scenario, ticks=10, overrides={"duration": 2.0})
    acts = _actions(vec, np.random.default_rng(1), 30)
    obs_v, _ = vec.reset(seed=0)
    seeds = np.random.default_rng(0).integers(0, 2**63 - 1, size=3)  # the vector env's draws for its fleets
    assert vec.observation_space.contains(obs_v)
    rec_v = [obs_v]
    rewards_v = []
    for a in acts:
        obs_v, r, term, trunc, _ = vec.step(a)
        assert not term.any() and not trunc.any()
        rec_v.append(obs_v)
        rewards_v.append(r)
    for b in (0, 2):
        env = FleetEnv(scenario, ticks=10, overrides={"duration": 2.0})
        obs, _ = env.reset(seed=int(seeds[b]))
        for j, a in enumerate(acts):
            for key in obs:
                assert np.array_equal(rec_v[j][key][b], obs[key]), f"{key} at step {j}"
            obs, r, *_ = env.step(a[b])
            assert rewards_v[j][b] == r
    assert np.abs(rec_v[-1]["state"][0] - rec_v[-1]["state"][2]).max() > 1e-4  # control: the fleets differ


def test_a_fleet_that_crashes_is_reset_at_the_next_step_while_the_others_fly_on():
    vec = _vec(3, ticks=20, crash_penalty=30.0, overrides={"duration": 3.0, "network.delay.tau": 0.2})
    obs0, info = vec.reset(seed=0)
    a = info["hover"].copy()
    a[1, :, 1] = vec.single_action_space.high[:, 1]  # fleet 1: full roll torque, it flips
    for j in range(200):
        obs, r, term, trunc, info = vec.step(a)
        if term.any():
            break
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert info["reason"][1] and not info["reason"][0], info["reason"]  # the divergence check's own words
    assert r[1] < -30.0
    t_crash = obs["time"][0, 0]
    obs, r, term, trunc, info = vec.step(a)  # NEXT_STEP autoreset: fleet 1's reset observation
    assert r[1] == 0.0 and not term[1] and not trunc[1]
    assert obs["time"][1, 0] == 0.0 and obs["time"][0, 0] == pytest.approx(t_crash + 0.02)
    np.testing.assert_allclose(obs["state"][1], obs0["state"][1], rtol=0, atol=1e-12)  # its initial state
    np.testing.assert_allclose(obs["neighbours"][1], obs0["neighbours"][1], rtol=0, atol=1e-12)  # an empty history
    assert np.array_equal(obs["ages"][1], obs0["ages"][1])
    a = info["hover"].copy()
    a[1, :, 3] = 1e-3  # a small yaw torque: it turns
    for _ in range(5):
        obs, r, term, *_ = vec.step(a)
    assert not term.any() and obs["time"][1, 0] == pytest.approx(0.1)  # flying again, its own clock
    assert np.abs(obs["state"][1] - obs0["state"][1]).max() > 1e-6


def test_episodes_are_truncated_at_the_duration_and_start_over():
    vec = _vec(2, ticks=10, overrides={"duration": 0.3})
    obs, info = vec.reset(seed=0)
    ends = []
    for j in range(40):
        obs, r, term, trunc, info = vec.step(info["hover"])
        if trunc.any():
            ends.append(j)
            assert trunc.all() and obs["time"][0, 0] == pytest.approx(0.3)
    assert ends == [29]
    assert obs["time"][0, 0] == pytest.approx(0.09)  # 40 steps: 30 in the first episode, a reset step, 9 more


def test_the_same_seed_gives_the_same_rollout():
    def roll(seed):
        vec = _vec(4, scenario="thesis-tv-random", ticks=10, overrides={"duration": 0.5})
        acts = _actions(vec, np.random.default_rng(5), 20)  # the same actions for every seed
        obs, info = vec.reset(seed=seed)
        out = [np.concatenate([obs["neighbours"].ravel(), obs["ages"].ravel()])]
        for a in acts:
            obs, *_ = vec.step(a)
            out.append(np.concatenate([obs["neighbours"].ravel(), obs["ages"].ravel()]))
        return np.stack(out)

    a, b, c = roll(3), roll(3), roll(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("kw, match", [
    (dict(scenario="nonesuch"), r"nonesuch"),
    (dict(num_envs=0), r"num_envs = 0: expected an integer >= 1"),
    (dict(ticks=0), r"ticks = 0: expected an integer >= 1"),
    (dict(controller="pid"), r"controller = 'pid': expected one of direct, residual"),
    (dict(render_mode="human"), r"render_mode = 'human': the vector env does not render"),
])
def test_bad_arguments_are_value_errors_naming_the_value(kw, match):
    args = {"scenario": "thesis-f", "num_envs": 2, **kw}
    with pytest.raises(ValueError, match=match):
        FleetVectorEnv(**args)


def test_bad_actions_and_a_step_before_reset():
    vec = FleetVectorEnv("thesis-f", 2)
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(np.zeros(vec.action_space.shape))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions of shape \(4, 4\): expected \(2, 4, 4\)"):
        vec.step(np.zeros((4, 4)))
    bad = np.zeros(vec.action_space.shape)
    bad[1, 2, 0] = -1.0
    with pytest.raises(ValueError, match=r"actions\[1, 2, 0\] = -1.0: outside the action space"):
        vec.step(bad)


def test_a_fleet_mujoco_refuses_ends_its_episode_with_the_error_and_the_others_fly_on():
    vec = _vec(3, ticks=20, overrides={"duration": 3.0})
    _, info = vec.reset(seed=0)
    for j in range(10):
        if j == 5:  # fleet 1's own model copy made invalid from t = 0.1 s: mju_error in its mj_step
            vec.unwrapped.envs[1].episode.loop.plant.model.opt.integrator = 77
        obs, r, term, trunc, info = vec.step(info["hover"])
        if term.any():
            break
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert info["reason"][1] == "MuJoCo error in mj_step: mj_step: invalid integrator"
    assert obs["time"][1, 0] == pytest.approx(0.1, abs=0.021)
    assert np.isfinite(obs["state"]).all()


def test_the_vector_env_flies_what_the_env_flies():
    """A formation (refused by the old batched tick): under the scenario's own controller (residual,
    zero actions) each fleet closes on its slots."""
    vec = _vec(2, "formation-v", ticks=100, controller="residual", reward="formation", overrides={"duration": 3.0})
    obs, info = vec.reset(seed=0)
    start = info["error"]
    for _ in range(20):
        obs, r, term, trunc, info = vec.step(np.zeros(vec.action_space.shape))
    assert not term.any() and np.isfinite(r).all() and (r <= 0).all()
    t = 20 * 100 / vec.unwrapped.sc.control_rate
    assert obs["time"][:, 0] == pytest.approx([t, t]) and (info["error"] < start - 0.5).all(), (start, info["error"])
