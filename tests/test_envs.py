"""Gymnasium and PettingZoo environments on the run's own loop: their own checkers pass; the same
seed gives the same rollout; what an agent observes is what the network delivered (a constant
delay reads back as every message's age, and a neighbour's row is its sender's state that long
ago); the scenario's own law through the residual action flies as the run does; bad arguments
raise what the APIs prescribe, naming the value."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import mjquad.envs
from mjquad.envs.fleet import FleetEnv

SHORT = {"duration": 1.0}


def test_gymnasium_s_checker_passes_and_make_finds_the_id():
    env = gym.make(mjquad.envs.ENV_ID, scenario="thesis-f", overrides=SHORT, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # the only remarks: the states' boxes are unbounded (a state has no physical bound until the run stops)
    assert all("infinity" in str(w.message) for w in caught), [str(w.message) for w in caught]
    frame = env.unwrapped.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5  # the fleet, not blank
    env.close()


def test_pettingzoo_s_parallel_api_test_passes():
    env = mjquad.envs.parallel_env("thesis-f", overrides=SHORT)
    parallel_api_test(env, num_cycles=20)
    assert env.possible_agents == ["follower_1", "follower_2", "follower_3"]


def _rollout(env, seed: int, steps: int):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, term, trunc, _ = env.step(env.action_space.sample())
        out.append((obs, reward))
        if term or trunc:
            break
    return out


def test_the_same_seed_gives_the_same_rollout_bit_for_bit():
    sc = {"duration": 0.5}  # its random delays are drawn from the seed
    a = _rollout(FleetEnv("thesis-tv-random", overrides=sc), 7, 20)
    b = _rollout(FleetEnv("thesis-tv-random", overrides=sc), 7, 20)
    c = _rollout(FleetEnv("thesis-tv-random", overrides=sc), 8, 20)
    flat = lambda r: np.concatenate([np.ravel(x) for step in r for x in (step[0].values() if isinstance(step, tuple)
                                                                          else step.values())])
    assert np.array_equal(flat(a), flat(b)) and [s[1] for s in a[1:]] == [s[1] for s in b[1:]]
    assert not np.array_equal(flat(a), flat(c))  # another seed: other random delays


def test_an_observation_is_what_the_network_delivered_with_its_age():
    """Constant delay 0.37 s: every age reads 0.37; at t = 0.8 s each neighbour row is its sender's
    state observed at t - 0.37 = 0.43 s (the history holds the 1 kHz ticks: exact samples)."""
    env = FleetEnv("thesis-f", ticks=10, controller="residual", overrides={"duration": 1.0, "network.delay.tau": 0.37})
    obs, _ = env.reset(seed=0)
    states = {0: obs["state"]}
    zero = np.zeros(env.action_space.shape)
    for j in range(1, 81):
        obs, *_ = env.step(zero)
        states[j] = obs["state"]
        assert np.array_equal(obs["ages"], np.full(env.e, 0.37))
    topo = env.episode.loop.setup.topology
    then = [j for j in states if abs(j * 0.01 - 0.43) < 1e-9]
    assert obs["time"][0] == pytest.approx(0.8) and then == [43]
    np.testing.assert_allclose(obs["neighbours"], states[43][topo.senders], rtol=0, atol=1e-12)
    assert np.abs(obs["neighbours"] - obs["state"][topo.senders]).max() > 1e-3  # not the senders' present state


def test_the_scenario_s_own_law_as_the_residual_flies_as_the_run_does():
    """Zero residual: the thesis law itself, so the episode's consensus error is the run's."""
    from mjquad.core import metrics
    from mjquad.sim import loop

    env = FleetEnv("thesis-f", ticks=100, controller="residual", overrides={"duration": 4.0})
    obs, info = env.reset(seed=0)
    errors = [info["error"]]
    while True:
        obs, reward, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        errors.append(info["error"])
        assert not term
        if trunc:
            break
    sc = env.episode.sc
    run = loop.run(sc)
    want = [metrics.consensus_error(s) for s in run.states[::10]]
    np.testing.assert_allclose(errors, want, rtol=1e-12, atol=1e-12)


def test_each_follower_sees_only_its_own_state_and_its_messages():
    env = mjquad.envs.parallel_env("thesis-f", ticks=10, controller="residual",
                                   overrides={"duration": 1.0, "network.delay.tau": 0.37})
    obs, _ = env.reset(seed=0)
    topo = env.episode.loop.setup.topology
    zero = {a: np.zeros(4) for a in env.agents}
    for _ in range(60):
        obs, rewards, terms, truncs, _ = env.step(zero)
    truth = env.episode.seen.s
    for j, agent in enumerate(env.possible_agents):
        i = env.rows[j]
        senders = topo.senders[topo.receivers == i]
        o = obs[agent]
        assert np.array_equal(o["state"], truth[i])  # no sensing: its own state as measured is the truth
        assert o["received"].sum() == senders.size and np.all(o["ages"][:senders.size] == 0.37)
        got = o["neighbours"][:senders.size]
        assert np.abs(got - truth[senders]).max() > 1e-3  # 0.37 s old, never the senders' true state now
        assert rewards[agent] < 0


@pytest.mark.parametrize("make, match", [
    (lambda: FleetEnv("no-such-preset"), "no-such-preset"),
    (lambda: FleetEnv("thesis-f", ticks=0), "ticks = 0"),
    (lambda: FleetEnv("thesis-f", controller="pid"), "controller = 'pid'"),
    (lambda: FleetEnv("thesis-f", reward="formation"), "has no \\[formation\\]"),
    (lambda: FleetEnv("thesis-f", overrides={"wind.sigma": 1e300}), "wind.sigma = 1e\\+300"),
    (lambda: mjquad.envs.parallel_env("thesis-f", leader="boss"), "leader = 'boss'"),
])
def test_bad_arguments_are_value_errors_naming_the_value(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_actions_and_steps_out_of_turn_raise_what_the_apis_prescribe():
    env = FleetEnv("thesis-f", ticks=50, overrides={"duration": 0.1})
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(env.action_space.shape))
    _, info = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of shape \(3,\)"):
        env.step(np.zeros(3))
    bad = info["hover"].copy()
    bad[2, 1] = 1e3
    with pytest.raises(ValueError, match=r"action\[2, 1\] = 1000.0: outside the action space"):
        env.step(bad)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"action\[2, 1\] = nan"):
        env.step(bad)
    _, _, term, trunc, _ = env.step(info["hover"])
    _, _, term, trunc, _ = env.step(info["hover"])
    assert trunc and not term
    with pytest.raises(gym.error.ResetNeeded, match="after the episode ended"):
        env.step(info["hover"])
    par = mjquad.envs.parallel_env("thesis-f", overrides={"duration": 0.1})
    par.reset(seed=0)
    with pytest.raises(ValueError, match="missing follower_3"):
        par.step({"follower_1": np.zeros(4), "follower_2": np.zeros(4)})


def test_a_crash_terminates_with_the_penalty_and_the_reason():
    """Zero thrust: the fleet falls and hits the floor (a collision with real MuJoCo contacts) or
    tilts away; the episode terminates there with the crash penalty, not at the duration."""
    env = FleetEnv("rendezvous-avoid", ticks=100, crash_penalty=50.0, overrides={"duration": 20.0})
    env.reset(seed=0)
    for _ in range(200):
        obs, reward, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        if term or trunc:
            break
    assert term and not trunc and info["reason"] and reward < -50.0
    assert info["t"] < 19.0


def test_rendering_does_not_change_the_rollout():
    """render() poses the model for the frame; the physics' own forward pass overwrites that."""
    seen = []
    for mode in (None, "rgb_array"):
        env = FleetEnv("thesis-f", ticks=10, controller="residual", render_mode=mode, overrides=SHORT)
        obs, _ = env.reset(seed=0)
        for _ in range(10):
            obs, *_ = env.step(np.zeros(env.action_space.shape))
            env.render()
        seen.append(obs["state"])
        env.close()
    assert np.array_equal(seen[0], seen[1])


def test_mujoco_raising_in_mj_step_terminates_the_episode_with_the_error():
    """A MuJoCo control callback (a user's, inside mj_step) makes the fleet model invalid from
    t = 0.5 s: the step ends the episode (terminated, MuJoCo's message), never an exception."""
    import mujoco

    env = FleetEnv("thesis-f", ticks=100, controller="residual", overrides={"duration": 3.0})
    _, info = env.reset(seed=0)
    nbody = env.episode.loop.plant.model.nbody

    def callback(m, d):
        if d.time >= 0.5 and m.nbody == nbody:
            m.opt.integrator = 77

    mujoco.set_mjcb_control(callback)
    try:
        for _ in range(30):
            obs, reward, term, trunc, info = env.step(np.zeros(env.action_space.shape))
            if term or trunc:
                break
    finally:
        mujoco.set_mjcb_control(None)
    assert term and not trunc
    assert info["reason"] == "MuJoCo error in mj_step: mj_step: invalid integrator"
    assert info["t"] == pytest.approx(0.5, abs=0.11)
