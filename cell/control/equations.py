"""The controller's equations, compiled with numba where they run every
control tick: the repulsive speed of equation (1), the pose error of
equation (3), the damped pseudo-inverses and the joint velocities of
equation (4) (controller.py has the system that calls them)."""

import math

import numba
import numpy as np

from cell.core.arrays import read_only
from cell.robot.kinematics import rotation_vector

# Task reference vector: desired TCP position (3), orientation as a
# quaternion w, x, y, z (4), task velocity [v; omega] (6).
REFERENCE_SIZE = 13


@numba.njit(cache=True)
def _repulsive_speeds(distance, v_max, rho, alpha):
    exponent = np.minimum((2.0 * np.abs(distance) / rho - 1.0) * alpha, 700)
    return v_max / (1.0 + np.exp(exponent))


def repulsive_speed(distance, v_max=0.3, rho=0.4, alpha=5.0):
    """Equation (1): the magnitude of the repulsive velocity [m/s] at a
    human-robot distance [m],
        V = V_MAX / (1 + exp((2 |d| / rho - 1) alpha)).
    Accepts arrays. With the paper's V_MAX = 0.3 m/s, rho = 0.4 m and
    alpha = 5 it is 0.298 at 0, 0.150 at rho / 2 and 0.002 at rho.
    """
    distance = np.asarray(distance, dtype=float)
    return _repulsive_speeds(distance.ravel(), v_max, rho, alpha).reshape(
        distance.shape)


def make_reference(X_WT, v_task=np.zeros(6)):
    """Packs a desired TCP pose and task velocity into the reference
    vector."""
    q = X_WT.rotation().ToQuaternion()
    return np.concatenate([X_WT.translation(), [q.w(), q.x(), q.y(), q.z()],
                           v_task])


@numba.njit(cache=True)
def _reference_pose_error(reference, X_WT):
    w, x, y, z = reference[3:7] / np.linalg.norm(reference[3:7])
    R_desired = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    R = np.empty((3, 3))                       # R_desired R_actual^T
    for i in range(3):
        for j in range(3):
            R[i, j] = R_desired[i, 0] * X_WT[j, 0] + \
                R_desired[i, 1] * X_WT[j, 1] + R_desired[i, 2] * X_WT[j, 2]
    error = np.empty(6)
    error[:3] = reference[:3] - X_WT[:3, 3]
    error[3:] = rotation_vector(R)
    return error


def reference_pose_error(reference, X_WT):
    """kinematics.pose_error of the reference's desired pose against X_WT,
    read straight from the reference vector (position, unit quaternion w,
    x, y, z): [position; axis * angle of R_desired R_actual^T]."""
    return _reference_pose_error(np.asarray(reference, dtype=float),
                                 read_only(X_WT.GetAsMatrix4()))


@numba.njit(cache=True)
def symmetric_eigen(A):
    """Eigenvalues (descending) and unit eigenvectors (columns) of a small
    symmetric matrix, by cyclic Jacobi rotations (Golub & Van Loan §8.5):
    for the 3 x 3 and 6 x 6 Gram matrices of the Jacobians it is several
    times faster than LAPACK's call overhead."""
    n = A.shape[0]
    A = A.copy()
    V = np.eye(n)
    scale = np.sum(A * A)
    for _ in range(60):
        off = 0.0
        for p in range(n - 1):
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= 1e-32 * scale:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if A[p, q] == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
                t = (1.0 if theta >= 0 else -1.0) / (
                    abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = A[k, p], A[k, q]
                    A[k, p], A[k, q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k], A[q, k] = c * apk - s * aqk, s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * vkp - s * vkq, s * vkp + c * vkq
    values = np.diag(A).copy()
    order = np.argsort(-values)
    return values[order], V[:, order]


@numba.njit(cache=True)
def _damped_pseudoinverses(J, ranks, damping, threshold):
    """J^T sum_k u_k u_k^T / (sigma_k^2 + lambda^2) over each matrix's own
    singular directions (sigma_k^2, u_k: the eigenpairs of J J^T), which is
    the damped sum_k sigma_k / (sigma_k^2 + lambda^2) v_k u_k^T."""
    batch, rows, columns = J.shape
    inverses = np.zeros((batch, columns, rows))
    for b in range(batch):
        gram = np.zeros((rows, rows))
        for i in range(rows):
            for j in range(i, rows):
                value = 0.0
                for k in range(columns):
                    value += J[b, i, k] * J[b, j, k]
                gram[i, j] = gram[j, i] = value
        sigma2, U = symmetric_eigen(gram)
        rank = min(ranks[b], rows, columns)
        smallest = math.sqrt(max(sigma2[rank - 1], 0.0))
        lam2 = (1.0 - (smallest / threshold) ** 2) * damping ** 2 \
            if smallest < threshold else 0.0
        projector = np.zeros((rows, rows))
        for k in range(rank):
            gain = 1.0 / max(sigma2[k] + lam2, 1e-300)
            for i in range(rows):
                for j in range(rows):
                    projector[i, j] += gain * U[i, k] * U[j, k]
        for c in range(columns):
            for i in range(rows):
                value = 0.0
                for j in range(rows):
                    value += J[b, j, c] * projector[j, i]
                inverses[b, c, i] = value
    return inverses


def damped_pseudoinverses(J, ranks, damping, threshold):
    """J^T (J J^T + lambda^2 I)^-1 of each matrix of a stack J (b, r, c),
    with lambda growing from 0 as its smallest singular value falls below
    `threshold` (Nakamura & Hanafusa; Chiaverini): exact away from
    singularities, bounded near them. ranks (b,): how many leading columns
    of each matrix are its own (the partial Jacobian of a point on link k
    has k columns; the zero columns after them get zero rows in its
    pseudo-inverse)."""
    return _damped_pseudoinverses(np.ascontiguousarray(J, dtype=float),
                                  np.asarray(ranks, dtype=np.int64),
                                  damping, threshold)


@numba.njit(cache=True)
def nearest_joints(points, joints):
    """The paper's knnsearch: for each point (n, 3) the index of its
    nearest joint (m, 3), the distance and the vector joint -> point."""
    n = points.shape[0]
    nearest = np.zeros(n, dtype=np.int64)
    distances = np.full(n, np.inf)
    vectors = np.zeros((n, 3))
    for i in range(n):
        for j in range(joints.shape[0]):
            x, y, z = points[i, 0] - joints[j, 0], \
                points[i, 1] - joints[j, 1], points[i, 2] - joints[j, 2]
            distance = math.sqrt(x * x + y * y + z * z)
            if distance < distances[i]:
                distances[i], nearest[i] = distance, j
                vectors[i, 0], vectors[i, 1], vectors[i, 2] = x, y, z
    return nearest, distances, vectors


@numba.njit(cache=True)
def potential_field(points, point_jacobians, tcp_jacobian, X_WT, joints,
                     clusters, counts, reference, K, v_max, rho, alpha,
                     damping, threshold, velocity_limits):
    """Equations (1)-(4) for one update, compiled: the nearest joint of
    every control point (the paper's knnsearch), each cluster's nearest
    point, its repulsive velocity, the TCP's resultant task velocity and
    the joint velocity command, saturated at velocity_limits keeping its
    direction. Returns (nearest,
    point distances, cluster points, cluster distances, repulsive,
    tcp_resultant, command)."""
    n = points.shape[0]
    nearest, point_distances, d_vectors = nearest_joints(points, joints)
    num_clusters = clusters.max()
    cluster_points = np.zeros(num_clusters, dtype=np.int64)
    d = np.full(num_clusters, np.inf)
    for i in range(n):
        c = clusters[i] - 1
        if point_distances[i] < d[c]:
            d[c], cluster_points[c] = point_distances[i], i
    speeds = _repulsive_speeds(d, v_max, rho, alpha)
    repulsive = np.empty((num_clusters, 3))                 # eq. (2)
    for c in range(num_clusters):
        repulsive[c] = speeds[c] * d_vectors[cluster_points[c]] / \
            max(d[c], 1e-9)
    tcp_resultant = reference[7:13] + K * _reference_pose_error(
        reference, X_WT)                                    # eq. (3)
    tcp_resultant[:3] += repulsive[num_clusters - 1]
    tcp_inverse = _damped_pseudoinverses(
        tcp_jacobian.reshape(1, 6, tcp_jacobian.shape[1]),
        np.array([min(tcp_jacobian.shape)]), damping, threshold)[0]
    # Equation (4); the other clusters' partial pseudo-inverses: their
    # Jacobians' columns beyond the joints moving the point are zero.
    chosen = cluster_points[:num_clusters - 1]
    partial = _damped_pseudoinverses(point_jacobians[chosen], counts[chosen],
                                     damping, threshold)
    command = np.zeros(tcp_inverse.shape[0])
    for j in range(command.shape[0]):
        for k in range(6):
            command[j] += tcp_inverse[j, k] * tcp_resultant[k]
        for c in range(num_clusters - 1):
            for k in range(3):
                command[j] += partial[c, j, k] * repulsive[c, k]
    scale = 0.0
    for j in range(command.shape[0]):
        scale = max(scale, abs(command[j]) / velocity_limits[j])
    if scale > 1.0:
        command /= scale
    return nearest, point_distances, cluster_points, d, repulsive, \
        tcp_resultant, command
