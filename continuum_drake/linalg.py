"""Small scalar-generic linear algebra (float, AutoDiffXd, Expression object arrays)."""

import numpy as np

from continuum_drake._scalar import Scalar, ScalarArrayLike, sqrt


def is_float_array(a: ScalarArrayLike) -> bool:
    """True unless ``a`` is (or converts to) an object array (AutoDiffXd, Expression)."""
    return np.asarray(a).dtype != object


def cross(a: ScalarArrayLike, b: ScalarArrayLike) -> np.ndarray:
    """Cross product of 3-vectors (or stacks [..., 3]) that also works on object arrays."""
    a = np.asarray(a)
    b = np.asarray(b)
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def skew(a: ScalarArrayLike) -> np.ndarray:
    """3x3 matrix [a]x with [a]x b = a x b."""
    return np.array(
        [[0.0 * a[0], -a[2], a[1]], [a[2], 0.0 * a[0], -a[0]], [-a[1], a[0], 0.0 * a[0]]]
    )


def rot_x(angle: Scalar) -> np.ndarray:
    """Rotation matrix about x by angle [rad] (eq. 3.1)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0 + 0.0 * c, 0.0 * c, 0.0 * c], [0.0 * c, c, -s], [0.0 * c, s, c]])


def rot_y(angle: Scalar) -> np.ndarray:
    """Rotation matrix about y by angle [rad] (eq. 3.2)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0 * c, s], [0.0 * c, 1.0 + 0.0 * c, 0.0 * c], [-s, 0.0 * c, c]])


def solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve A x = b for symmetric positive definite A.

    numpy's LAPACK solve for float arrays; an unpivoted Cholesky (safe for SPD matrices)
    for AutoDiffXd and Expression object arrays.
    """
    if is_float_array(A) and is_float_array(b):
        return np.linalg.solve(A, b)
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = A[j, j] - sum(L[j][k] * L[j][k] for k in range(j))
        L[j][j] = sqrt(diag)
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return np.array(x)
