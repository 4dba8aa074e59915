"""Integrating simulated IMU samples back to a trajectory (RK4), to check them against the truth."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

G = np.array([0.0, 0.0, -9.81])


def _qmul(a, b):
    x1, y1, z1, w1 = a.T
    x2, y2, z2, w2 = b.T
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def _deriv(q, v, f, w):
    """d/dt of (q xyzw world<-body, v, p) given body specific force f and rate w."""
    R = Rotation.from_quat(q).as_matrix()
    dq = 0.5 * _qmul(q[None], np.array([[w[0], w[1], w[2], 0.0]]))[0]
    return dq, R @ f + G, v


def integrate_rk4(t, acc, gyr, q0, v0, p0):
    """Classical RK4 with step 2*dt: the middle sample serves both midpoint stages."""
    q, v, p = q0.copy(), v0.copy(), p0.copy()
    out_t, out_p = [t[0]], [p.copy()]
    for i in range(0, len(t) - 2, 2):
        h = t[i + 2] - t[i]
        k1 = _deriv(q, v, acc[i], gyr[i])
        s2 = (q + h / 2 * k1[0], v + h / 2 * k1[1])
        k2 = _deriv(s2[0] / np.linalg.norm(s2[0]), s2[1], acc[i + 1], gyr[i + 1])
        s3 = (q + h / 2 * k2[0], v + h / 2 * k2[1])
        k3 = _deriv(s3[0] / np.linalg.norm(s3[0]), s3[1], acc[i + 1], gyr[i + 1])
        s4 = (q + h * k3[0], v + h * k3[1])
        k4 = _deriv(s4[0] / np.linalg.norm(s4[0]), s4[1], acc[i + 2], gyr[i + 2])
        v_old = v
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        q /= np.linalg.norm(q)
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        p = p + h / 6 * (v_old + 2 * s2[1] + 2 * s3[1] + s4[1])
        out_t.append(t[i + 2])
        out_p.append(p.copy())
    return np.array(out_t), np.array(out_p), q
