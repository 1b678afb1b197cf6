"""The realistic effects in the closed loop: the controller and the network see the measured state, the
recording keeps the true one; the wind is recorded (also when streamed); same seed, same bits."""

import dataclasses

import numpy as np

from mjquad.scenario import schema as S
from mjquad.sim import loop

WAYPOINT = (1.0, 2.0, 10.0)


def _scenario(**tables):
    return S.Scenario(
        name="sense", topology=S.GraphConfig(adjacency=((0, 0), (1, 0))), gains="thesis-f-0.5",
        network=S.NetworkConfig(delay=S.DelayConfig(tau=0.05)),
        initial=S.InitialConfig(preset=None, positions=(WAYPOINT, (0.0, 0.0, 10.0))),
        leader=S.LeaderConfig(motion="waypoints", waypoints=(WAYPOINT,), dwell=1e6),
        duration=2.0, physics_rate=250.0, control_rate=250.0, record_rate=50.0, seed=4, **tables,
    )


NOISY = S.SensingConfig(position_noise=0.2, velocity_noise=0.1, rate=50.0, latency=0.02)


def test_controller_sees_the_measurement_the_recording_the_truth():
    clean = loop.run(_scenario())
    noisy = loop.run(_scenario(sensing=NOISY))
    assert clean.status == noisy.status == "completed"
    # The virtual leader is prescribed: its recorded (true) position is the waypoint, noise or not.
    np.testing.assert_array_equal(noisy.states[:, 0, 0:3], np.tile(WAYPOINT, (len(noisy.times), 1)))
    # The follower's commands react to 0.2 m of position noise; its true path stays smooth.
    du = np.abs(noisy.actuators[:, 1, 1:3] - clean.actuators[:, 1, 1:3]).max()
    assert du > 2e-4  # 1.3e-3 N m measured (identical runs differ by 0)
    acc = np.diff(noisy.states[:, 1, 6:9], 2, axis=0)  # second difference of the true velocity
    assert np.abs(acc).max() < 0.05  # noise of 0.1 m/s per sample would show here as ~0.1-0.4
    again = loop.run(_scenario(sensing=NOISY))
    assert np.array_equal(again.states, noisy.states)  # same seed, same bits


def test_wind_is_recorded_in_memory_and_streamed(tmp_path):
    sc = _scenario(aero=S.AeroConfig(body_drag=True), wind=S.WindConfig(mean=(3.0, 0.0, 0.0), sigma=0.5))
    mem = loop.run(sc)
    streamed = loop.run(sc, stream=tmp_path / "out")
    w = mem.extra["wind"]
    assert w.shape == (len(mem.times), 2, 3) and np.isfinite(w).all()
    assert np.array_equal(np.asarray(streamed.extra["wind"]), w) and np.array_equal(np.asarray(streamed.states), mem.states)
    assert abs(w[..., 0].mean() - 3.0) < 1.5 and w[..., 0].std() > 0.05  # gusts about the mean
    calm = loop.run(dataclasses.replace(sc, wind=S.WindConfig()))
    assert "wind" not in calm.extra


def test_preflight_counts_the_wind_record():
    from mjquad.sim import recorder

    sc = _scenario(aero=S.AeroConfig(body_drag=True), wind=S.WindConfig(mean=(3.0, 0.0, 0.0)))
    topo = loop.resolve(sc).topology
    n = recorder.sample_count(sc.duration, sc.control_rate, sc.controls_per_record)
    calm = recorder.recording_bytes(dataclasses.replace(sc, wind=S.WindConfig()), topo)
    assert recorder.recording_bytes(sc, topo) - calm == n * 2 * 3 * 8  # (T, N, 3) float64
    rec = loop._Loop(loop.resolve(sc), None).rec
    assert sum(a.nbytes for a in rec.extras.values()) == n * 2 * 3 * 8
