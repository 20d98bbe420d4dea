import numpy as np
import pytest

from quadformation import frames


def random_euler(rng, n=50):
    return np.stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n),
                     rng.uniform(-np.pi, np.pi, n)], axis=-1)


def test_quaternion_and_eq1_rotation_agree(rng):
    e = random_euler(rng)
    R_eq1 = frames.euler_to_rotmat(e)
    R_q = frames.quat_to_rotmat(frames.euler_to_quat(e))
    np.testing.assert_allclose(R_q, R_eq1, atol=1e-12)
    # R[1,1] = s phi s theta s psi + c psi c phi (the corrected Eq. 1 entry)
    f, t, s = e[:, 0], e[:, 1], e[:, 2]
    np.testing.assert_allclose(R_eq1[:, 1, 1],
                               np.sin(f) * np.sin(t) * np.sin(s) + np.cos(s) * np.cos(f))


def test_rotmat_is_rz_ry_rx(rng):
    e = random_euler(rng, 5)
    for (f, t, s), R in zip(e, frames.euler_to_rotmat(e)):
        Rx = np.array([[1, 0, 0], [0, np.cos(f), -np.sin(f)], [0, np.sin(f), np.cos(f)]])
        Ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
        Rz = np.array([[np.cos(s), -np.sin(s), 0], [np.sin(s), np.cos(s), 0], [0, 0, 1]])
        np.testing.assert_allclose(R, Rz @ Ry @ Rx, atol=1e-12)


def test_euler_round_trips(rng):
    e = random_euler(rng)
    np.testing.assert_allclose(frames.quat_to_euler(frames.euler_to_quat(e)), e, atol=1e-10)
    np.testing.assert_allclose(frames.rotmat_to_euler(frames.euler_to_rotmat(e)), e, atol=1e-10)


def test_euler_rates_match_finite_difference_of_attitude(rng):
    # omega_body from W(phi, theta) must equal the body rate of R(t): skew(w) = R^T R_dot.
    e = random_euler(rng, 10)
    de = rng.normal(size=e.shape)
    h = 1e-6
    Rdot = (frames.euler_to_rotmat(e + h * de) - frames.euler_to_rotmat(e - h * de)) / (2 * h)
    W = np.einsum("nji,njk->nik", frames.euler_to_rotmat(e), Rdot)
    w_fd = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=-1)
    w = frames.euler_rates_to_body_rates(e, de)
    np.testing.assert_allclose(w, w_fd, atol=1e-6)
    np.testing.assert_allclose(frames.body_rates_to_euler_rates(e, w), de, atol=1e-9)


def test_paper_state_round_trip(rng):
    x = rng.normal(size=(20, 12))
    x[:, frames.ANGLES] = random_euler(rng, 20)
    qpos, qvel = frames.paper_to_mujoco(x)
    np.testing.assert_allclose(frames.mujoco_to_paper(qpos, qvel), x, atol=1e-9)


@pytest.mark.parametrize("a,w", [(np.pi, np.pi), (-np.pi, np.pi), (3 * np.pi / 2, -np.pi / 2),
                                 (0.1, 0.1), (-7.0, -7.0 + 2 * np.pi)])
def test_wrap_angle(a, w):
    assert frames.wrap_angle(a) == pytest.approx(w)
