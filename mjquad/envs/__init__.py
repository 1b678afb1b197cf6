"""Learning environments on the run's own closed loop: ``gymnasium.make("mjquad/Fleet-v0")`` (one
agent, the whole fleet: :mod:`mjquad.envs.fleet`), ``gymnasium.make_vec("mjquad/Fleet-v0",
num_envs=64)`` (many fleets on the batched tick: :mod:`mjquad.envs.vector`) and :func:`parallel_env`
(PettingZoo: one agent a follower, :mod:`mjquad.envs.parallel`). Needs the ``learn`` extra (``pip install mjquad[learn]``).
"""

from __future__ import annotations

try:
    import gymnasium as _gym
except ImportError as exc:  # pragma: no cover - the learn extra is not installed
    raise ImportError("mjquad.envs needs Gymnasium and PettingZoo: pip install 'mjquad[learn]'") from exc

ENV_ID = "mjquad/Fleet-v0"
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="mjquad.envs.fleet:FleetEnv", disable_env_checker=False,
                  vector_entry_point="mjquad.envs.vector:make_vec")  # make_vec(..., vectorization_mode="vector_entry_point")


def parallel_env(scenario="thesis-f", **kw):
    """The PettingZoo ``ParallelEnv`` of ``scenario`` (:class:`mjquad.envs.parallel.FollowerEnv`)."""
    from mjquad.envs.parallel import FollowerEnv

    return FollowerEnv(scenario, **kw)
