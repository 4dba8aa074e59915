"""Two-stage degeneracy test of the map factor (paper §II-B.2) and the partial information.

All 6-vectors and 6x6 matrices are in gtsam's Pose3 tangent order [rot, trans] with right
perturbation T Exp(xi); the per-correspondence Jacobian of a point-to-plane residual
r = n.(T p - q) is J = [p x n_b, n_b] with n_b = R^T n the map normal in the body frame.

Stage 1, spectrum (eq. 1): D_e = sum_i (1/lambda_i) (1 - |e_i . v_i| / (|e_i||v_i|))^2 on the
normalised Hessian (per inlier, rotation scaled by a characteristic length so both blocks are
dimensionless). e_i are its eigenvectors; the reference v_i is the state axis e_i is closest to.
D_e is large when a weak direction (small lambda_i) is also a mixture of several state axes,
the oblique degeneracy that per-axis counting cannot see. Directions whose normalised
eigenvalue is below ``eig_thres`` are dropped whatever D_e says.

Stage 2, per-axis constraint counts (X-ICP): each correspondence is assigned to the translation
axis of its largest |n_b| component, giving N_x, N_y, N_z. The paper writes s_i = N_i / N_min,
which is >= 1 by construction and cannot be compared with a threshold below 1; we use
s_i = N_i / N_max in [0, 1]: the axis constrained by less than ``s_thres`` of the best-constrained
axis's points is flagged (a corridor: walls and floor give y and z, almost nothing gives x).

The result is the information restricted to the well-conditioned subspace: eigen-directions
kept, flagged translation axes projected out. The degenerate directions get (almost) zero
information, so the graph leaves them to odometry and IMU instead of pinning them or
dropping the whole factor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paloc.core.arrays import FloatArray, IntArray

AXES = "xyz"


@dataclass
class DegeneracyResult:
    d_e: float
    eigenvalues: FloatArray  # (6,) normalised, ascending
    eigenvectors: FloatArray  # (6, 6) columns, tangent order
    counts: IntArray  # (3,) N_x, N_y, N_z
    ratios: FloatArray  # (3,) s_x, s_y, s_z = N_i / N_max
    spectral_flag: bool
    axis_flags: list[str] = field(default_factory=list)
    dropped_eigen: int = 0
    kept_rank: int = 6

    @property
    def degenerate(self) -> bool:
        return self.kept_rank < 6


def point_to_plane_jacobians(points_body: FloatArray, normals_body: FloatArray) -> FloatArray:
    """(N, 6) rows [p x n_b, n_b]: d r / d xi for each correspondence."""
    return np.hstack([np.cross(points_body, normals_body), normals_body])


def axis_counts(normals_body: FloatArray) -> IntArray:
    """N_x, N_y, N_z: correspondences whose normal is mostly along each body axis."""
    if len(normals_body) == 0:
        return np.zeros(3, dtype=int)
    best = np.argmax(np.abs(normals_body), axis=1)
    return np.bincount(best, minlength=3)[:3]


def spectrum_measure(eigenvalues: FloatArray, eigenvectors: FloatArray) -> float:
    """Eq. (1) with v_i the state axis closest to eigenvector e_i (unit vectors)."""
    cos = np.max(np.abs(eigenvectors), axis=0)  # |e_i . v_i| for the best axis v_i
    lam = np.maximum(eigenvalues, 1e-12)
    return float(np.sum((1.0 - cos) ** 2 / lam))


def analyse(
    H: FloatArray,
    normals_body: FloatArray,
    num_inliers: int,
    *,
    char_length: float,
    de_thres: float,
    eig_thres: float,
    s_thres: float,
) -> DegeneracyResult:
    """Run both stages on an (unscaled) point-to-plane Hessian and the inlier normals."""
    scale = np.array([1 / char_length] * 3 + [1.0] * 3)
    Hn = H * np.outer(scale, scale) / max(num_inliers, 1)
    lam, vec = np.linalg.eigh(Hn)
    d_e = spectrum_measure(lam, vec)
    weak = lam < eig_thres
    counts = axis_counts(normals_body)
    ratios = counts / max(int(counts.max()), 1)
    axis_flags = [AXES[i] for i in range(3) if ratios[i] < s_thres]
    spectral = bool(d_e > de_thres or weak.any())
    return DegeneracyResult(
        d_e=d_e,
        eigenvalues=lam,
        eigenvectors=vec,
        counts=counts,
        ratios=ratios,
        spectral_flag=spectral,
        axis_flags=axis_flags,
        dropped_eigen=int(weak.sum()),
    )


def restrict_information(
    info: FloatArray, result: DegeneracyResult, char_length: float, eps: float = 1e-9
) -> FloatArray:
    """Information projected onto the well-conditioned subspace (a partial prior).

    Works in the scaled basis of ``analyse`` (x = S^-1 xi), where the eigenvectors are
    orthonormal: weak eigen-directions are removed, then each flagged translation axis is
    projected out, and the result is mapped back (info = S^-1 I_s S^-1). A tiny ``eps`` times the
    largest eigenvalue keeps the matrix positive definite for gtsam; along removed directions
    that is a sigma some 3e4 times larger than along the kept ones, i.e. free.
    """
    scale = np.array([1 / char_length] * 3 + [1.0] * 3)
    Is = info * np.outer(scale, scale)
    X = result.eigenvectors[:, result.dropped_eigen :]  # eigh sorts ascending
    P = X @ X.T
    for axis in result.axis_flags:
        j = 3 + AXES.index(axis)
        D = np.eye(6)
        D[j, j] = 0.0
        P = D @ P @ D
    restricted = P @ Is @ P
    restricted = 0.5 * (restricted + restricted.T)
    w, U = np.linalg.eigh(restricted)
    top = max(float(w.max()), 1e-12)
    result.kept_rank = int(np.sum(w > 1e-6 * top)) if w.max() > 0 else 0
    w = np.maximum(w, eps * top)
    Is_r = (U * w) @ U.T
    restricted_info: FloatArray = Is_r / np.outer(scale, scale)
    return restricted_info


def conditioning_covariance(
    result: DegeneracyResult,
    char_length: float,
    sigma_trans: float,
    lambda_ref: float,
    sigma_cap: float,
    free: FloatArray | None = None,
) -> FloatArray:
    """Extra 6x6 covariance for a registration of this scan's geometry (the front end's).

    ICP covariance scales with H^-1: along a normalised eigen-direction with lambda_i below
    ``lambda_ref`` the front end's relative pose is sqrt(lambda_ref / lambda_i) times less
    certain than its nominal sigma, capped at ``sigma_cap``; ``free`` directions (the map
    factor's dropped ones) get the cap. Directions are mapped back from the scaled basis, so a
    rotation direction carries sigma / char_length rad per unit.
    """
    scale = np.array([1 / char_length] * 3 + [1.0] * 3)
    lam = np.maximum(result.eigenvalues, 1e-12)
    gain = np.clip(lambda_ref / lam - 1.0, 0.0, (sigma_cap / sigma_trans) ** 2)
    D = result.eigenvectors * scale[:, None]
    cov = (D * (gain * sigma_trans**2)) @ D.T
    if free is not None and free.size:
        cov = cov + sigma_cap**2 * free @ free.T
    symmetric: FloatArray = 0.5 * (cov + cov.T)
    return symmetric


def weak_information(
    info: FloatArray, free: FloatArray, sigma: float, char_length: float, inflation: float
) -> tuple[FloatArray, FloatArray]:
    """What ``info`` measures along the ``free`` tangent directions to within ``sigma``.

    A flagged direction is not always unmeasured: where the scan sees the end of a passage,
    its few points fix the position along it to a centimetre or two, and the IMU alone lets a
    long stretch of the passage drift by several. Eigen-directions of the free block whose
    sigma (times ``inflation``; metres, rotations times ``char_length``) is within ``sigma``
    are kept with that inflated sigma; the rest stay free. Returns the 6x6 information to add
    and the (6, d) tangent directions kept (d may be 0).
    """
    if free is None or not free.size or sigma <= 0:
        return np.zeros((6, 6)), np.zeros((6, 0))
    scale = np.array([char_length] * 3 + [1.0] * 3)  # tangent -> metres
    Q, _ = np.linalg.qr(free * scale[:, None])  # orthonormal free basis, metric coordinates
    inv = 1.0 / scale
    block = Q.T @ (info * np.outer(inv, inv)) @ Q  # information along Q, per metre^2
    w, V = np.linalg.eigh(0.5 * (block + block.T))
    w = w / inflation**2
    keep = w >= 1.0 / sigma**2
    B = Q @ V[:, keep]
    weak = (B * w[keep]) @ B.T * np.outer(inv, inv)
    return weak, B * inv[:, None]
