import mujoco
import numpy as np

from mjquad.core.rotation import W, W_dot, W_inv, body_rate_to_euler_rate, euler_to_matrix, euler_to_quat, quat_to_euler


def _eta(rng, n=200):
    return np.column_stack([rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def test_quaternion_round_trip_and_mujoco_agreement():
    rng = np.random.default_rng(0)
    eta = _eta(rng)
    q = euler_to_quat(eta)
    np.testing.assert_allclose(quat_to_euler(q), eta, atol=1e-12)
    R = np.zeros(9)
    for qi, Ri in zip(q[:20], euler_to_matrix(eta[:20])):
        mujoco.mju_quat2Mat(R, qi)
        np.testing.assert_allclose(R.reshape(3, 3), Ri, atol=1e-14)


def test_W_relations():
    rng = np.random.default_rng(1)
    eta = _eta(rng)
    eta_dot = rng.normal(size=eta.shape)
    np.testing.assert_allclose(W(eta) @ W_inv(eta), np.broadcast_to(np.eye(3), (len(eta), 3, 3)), atol=1e-9)
    nu = np.einsum("nij,nj->ni", W(eta), eta_dot)
    np.testing.assert_allclose(body_rate_to_euler_rate(eta, nu), eta_dot, atol=1e-9)
    # W_dot by central differences along eta_dot
    h = 1e-6
    fd = (W(eta + h * eta_dot) - W(eta - h * eta_dot)) / (2 * h)
    np.testing.assert_allclose(W_dot(eta, eta_dot), fd, atol=1e-7)


def test_body_rate_matches_mujoco_quaternion_derivative():
    """nu = W eta_dot is the body angular velocity MuJoCo integrates (mju_quatIntegrate)."""
    rng = np.random.default_rng(2)
    eta = _eta(rng, 20) * 0.5
    eta_dot = rng.normal(size=eta.shape)
    nu = np.einsum("nij,nj->ni", W(eta), eta_dot)
    h = 1e-7
    for e, ed, w in zip(eta, eta_dot, nu):
        q = euler_to_quat(e)
        mujoco.mju_quatIntegrate(q, w, h)
        np.testing.assert_allclose((quat_to_euler(q) - e) / h, ed, atol=1e-5)
