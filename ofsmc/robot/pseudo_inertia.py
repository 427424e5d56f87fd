r"""A body's pseudo-inertia, the test of physical consistency, and the log-det geometry on it.

A body's 10 parameters (Pinocchio's order ``π = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz,
I_zz]``, ``h = m c`` and ``I`` about the body frame's origin) are physically consistent — some
density on some region gives them — iff its pseudo-inertia

.. math:: J(\pi) = \begin{bmatrix} \tfrac12 \mathrm{tr}(I) 1 - I & h \\ h^T & m \end{bmatrix}

is positive semidefinite, and strictly so unless the mass sits on a plane, a line or a point
(Wensing, Kim & Slotine, RA-L 2017). J is linear in π, with the inverse ``I = tr(Σ) 1 − Σ`` for
``Σ`` its upper-left block. Its adjoint maps a matrix G to the vector g with ``⟨G, J(δπ)⟩ =
gᵀδπ`` for every δπ: the gradient of a function of π, written as a matrix on J, is
``G = adjoint⁻¹(g)`` (:func:`gradient_matrix`).

The log-det divergence of ψ(J) = −log det J,

.. math:: d_\psi(J \,\|\, \hat J) = \log\det \hat J - \log\det J + \mathrm{tr}(\hat J^{-1} J) - 4,

is ≥ 0, zero only at ``Ĵ = J``, and infinite on the boundary of the cone: the Bregman
divergence of the physically consistent adaptation (:func:`ofsmc.control.adaptation.mirror_update`).
Everything here is compiled (numba), for one body at a time and for a whole log.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["NONPHYSICAL", "body_errors", "box_guess", "cholesky4", "divergence_rows",
           "gradient_matrix", "log_det_divergence", "min_eigenvalue_jacobi", "min_eigenvalues",
           "pi_from_pseudo", "pseudo_inertia", "scaled_bodies"]

#: a body counts as non-physical when its pseudo-inertia's smallest eigenvalue is below this
#: [kg·m²] (not 0: a point mass, like the paper's, has a singular J, and rounding moves it)
NONPHYSICAL = -1e-12


@njit(cache=True)
def pseudo_inertia(p, J):
    """``J = J(π)`` (4×4) of one body's 10 parameters ``p``."""
    m, hx, hy, hz = p[0], p[1], p[2], p[3]
    ixx, ixy, iyy, ixz, iyz, izz = p[4], p[5], p[6], p[7], p[8], p[9]
    half = 0.5 * (ixx + iyy + izz)
    J[0, 0], J[1, 1], J[2, 2] = half - ixx, half - iyy, half - izz
    J[0, 1] = J[1, 0] = -ixy
    J[0, 2] = J[2, 0] = -ixz
    J[1, 2] = J[2, 1] = -iyz
    J[0, 3] = J[3, 0] = hx
    J[1, 3] = J[3, 1] = hy
    J[2, 3] = J[3, 2] = hz
    J[3, 3] = m


@njit(cache=True)
def pi_from_pseudo(J, p):
    """The 10 parameters of a (symmetric) pseudo-inertia: the inverse of :func:`pseudo_inertia`."""
    tr = J[0, 0] + J[1, 1] + J[2, 2]
    p[0] = J[3, 3]
    p[1], p[2], p[3] = J[0, 3], J[1, 3], J[2, 3]
    p[4], p[6], p[9] = tr - J[0, 0], tr - J[1, 1], tr - J[2, 2]
    p[5], p[7], p[8] = -J[0, 1], -J[0, 2], -J[1, 2]


@njit(cache=True)
def gradient_matrix(g, G):
    """The symmetric G with ``⟨G, J(δπ)⟩ = gᵀδπ`` for every δπ (g a gradient in π)."""
    # tr(G J) = tr(A I) + 2 G_h·h + G_mm m with A = ½ tr(G_Σ) 1 − G_Σ, and tr(A I) counts each
    # off-diagonal product of inertia twice
    a00, a11, a22 = g[4], g[6], g[9]
    a01, a02, a12 = 0.5 * g[5], 0.5 * g[7], 0.5 * g[8]
    tr = a00 + a11 + a22  # G_Σ = tr(A) 1 − A, the same form as the map Σ ↔ I
    G[0, 0], G[1, 1], G[2, 2] = tr - a00, tr - a11, tr - a22
    G[0, 1] = G[1, 0] = -a01
    G[0, 2] = G[2, 0] = -a02
    G[1, 2] = G[2, 1] = -a12
    G[0, 3] = G[3, 0] = 0.5 * g[1]
    G[1, 3] = G[3, 1] = 0.5 * g[2]
    G[2, 3] = G[3, 2] = 0.5 * g[3]
    G[3, 3] = g[0]


@njit(cache=True)
def cholesky4(A, L):
    """The lower Cholesky factor ``L`` of a symmetric 4×4 ``A`` in place of LAPACK's (no
    allocation); ``False`` (L partly written) when a pivot is not positive: A is not positive
    definite."""
    for j in range(4):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:  # also NaN
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, 4):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def _divergence_factored(L, logdet, Jh, Lh):
    """``d_ψ(J ‖ Ĵ)`` from J's Cholesky factor ``L`` and ``log det J``: inf when Ĵ is not
    positive definite. tr(Ĵ⁻¹J) = ‖Lh⁻¹L‖_F², and Lh⁻¹L is lower triangular (forward
    substitution, column by column)."""
    if not cholesky4(Jh, Lh):
        return math.inf
    logdet_h = 0.0
    for i in range(4):
        logdet_h += 2.0 * math.log(Lh[i, i])
    tr = 0.0
    x = np.empty(4)
    for j in range(4):
        for i in range(j, 4):
            acc = L[i, j]
            for k in range(j, i):
                acc -= Lh[i, k] * x[k]
            x[i] = acc / Lh[i, i]
            tr += x[i] * x[i]
    return logdet_h - logdet + tr - 4.0


@njit(cache=True)
def log_det_divergence(J, Jh):
    """``d_ψ(J ‖ Ĵ)`` for positive definite J and Ĵ (``inf`` when Ĵ is not)."""
    L, Lh = np.empty((4, 4)), np.empty((4, 4))
    if not cholesky4(J, L):
        return math.inf if not cholesky4(Jh, Lh) else math.nan
    logdet = 0.0
    for i in range(4):
        logdet += 2.0 * math.log(L[i, i])
    return _divergence_factored(L, logdet, Jh, Lh)


@njit(cache=True)
def _orthonormalize(Q):
    """Modified Gram–Schmidt on Q's columns (the warm start's basis stays orthonormal to
    rounding however many samples it has been carried)."""
    for j in range(4):
        for k in range(j):
            d = 0.0
            for i in range(4):
                d += Q[i, k] * Q[i, j]
            for i in range(4):
                Q[i, j] -= d * Q[i, k]
        nrm = 0.0
        for i in range(4):
            nrm += Q[i, j] * Q[i, j]
        nrm = math.sqrt(nrm)
        for i in range(4):
            Q[i, j] /= nrm


@njit(cache=True)
def min_eigenvalue_jacobi(J, Q, A, T):
    """The smallest eigenvalue of a symmetric 4×4 ``J`` by cyclic Jacobi rotations started
    from the basis ``Q`` (orthonormal columns; updated to J's eigenvectors, so the next,
    nearby J of a log starts almost diagonal and needs about one sweep). ``A``, ``T``: 4×4
    scratch.
    Jacobi's eigenvalues are accurate to rounding relative to ‖J‖ (tested against LAPACK)."""
    _orthonormalize(Q)
    for k in range(4):  # A = Qᵀ (J Q), J Q first
        for j in range(4):
            t = 0.0
            for m in range(4):
                t += J[k, m] * Q[m, j]
            T[k, j] = t
    for i in range(4):
        for j in range(i, 4):
            acc = 0.0
            for k in range(4):
                acc += Q[k, i] * T[k, j]
            A[i, j] = acc
            A[j, i] = acc
    fro = 0.0
    for i in range(4):
        for j in range(4):
            fro += A[i, j] * A[i, j]
    for _ in range(16):  # converges quadratically; 16 sweeps is far more than ever needed
        off = 0.0
        for p in range(3):
            for q in range(p + 1, 4):
                off += A[p, q] * A[p, q]
        if off <= 1e-28 * fro:  # each off-diagonal ≤ 1e-14 ‖J‖: λ moved by less (Weyl)
            break
        for p in range(3):
            for q in range(p + 1, 4):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                th = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(th) + math.sqrt(th * th + 1.0))
                if th < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(4):  # A ← A P, Q ← Q P
                    akp, akq = A[k, p], A[k, q]
                    A[k, p], A[k, q] = c * akp - s * akq, s * akp + c * akq
                    qkp, qkq = Q[k, p], Q[k, q]
                    Q[k, p], Q[k, q] = c * qkp - s * qkq, s * qkp + c * qkq
                for k in range(4):  # A ← Pᵀ A
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k], A[q, k] = c * apk - s * aqk, s * apk + c * aqk
    low = A[0, 0]
    for i in range(1, 4):
        low = min(low, A[i, i])
    return low


@njit(cache=True, nogil=True)
def min_eigenvalues(PI, out):
    """The smallest eigenvalue of every body's pseudo-inertia at every sample:
    ``PI`` (samples, bodies, 10) → ``out`` (samples, bodies). Jacobi rotations warm-started
    from the body's previous sample (:func:`min_eigenvalue_jacobi`): a log's bodies change
    little from sample to sample."""
    nb = PI.shape[1]
    J, A, T = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    Q = np.zeros((nb, 4, 4))
    for b in range(nb):
        for i in range(4):
            Q[b, i, i] = 1.0
    for k in range(PI.shape[0]):
        for b in range(nb):
            pseudo_inertia(PI[k, b], J)
            out[k, b] = min_eigenvalue_jacobi(J, Q[b], A, T)


@njit(cache=True, nogil=True)
def body_errors(PI, truth, mass, com, inertia):
    """Per sample and body, the estimate's error in mass [kg], centre of mass [m] and
    rotational inertia about the centre of mass [kg·m², Frobenius norm]."""
    for k in range(PI.shape[0]):
        for b in range(PI.shape[1]):
            p, t = PI[k, b], truth[b]
            mass[k, b] = abs(p[0] - t[0])
            ce = 0.0
            ie = 0.0
            cp = np.empty(3)
            ct = np.empty(3)
            for i in range(3):
                cp[i] = p[1 + i] / p[0] if p[0] != 0.0 else math.nan
                ct[i] = t[1 + i] / t[0]
                ce += (cp[i] - ct[i]) ** 2
            com[k, b] = math.sqrt(ce)
            # I_c = I − m (|c|² 1 − c cᵀ), entries in π's order
            for e, (i, j) in enumerate(((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))):
                dp = (cp[0] ** 2 + cp[1] ** 2 + cp[2] ** 2 if i == j else 0.0) - cp[i] * cp[j]
                dt = (ct[0] ** 2 + ct[1] ** 2 + ct[2] ** 2 if i == j else 0.0) - ct[i] * ct[j]
                d = (p[4 + e] - p[0] * dp) - (t[4 + e] - t[0] * dt)
                ie += d * d * (1.0 if i == j else 2.0)
            inertia[k, b] = math.sqrt(ie)


@njit(cache=True, nogil=True)
def divergence_rows(p_true, P_hat, out):
    """``d_ψ(J(p_true) ‖ J(P_hat[k]))`` for every row k (inf where an estimate is not positive
    definite; NaN for every row when the truth is not). The truth's factor once, each row a
    4×4 Cholesky and a triangular solve: no allocation per row."""
    J, Jh, L, Lh = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    pseudo_inertia(p_true, J)
    if not cholesky4(J, L):
        for k in range(P_hat.shape[0]):
            pseudo_inertia(P_hat[k], Jh)
            out[k] = math.inf if not cholesky4(Jh, Lh) else math.nan
        return
    logdet = 0.0
    for i in range(4):
        logdet += 2.0 * math.log(L[i, i])
    for k in range(P_hat.shape[0]):
        pseudo_inertia(P_hat[k], Jh)
        out[k] = _divergence_factored(L, logdet, Jh, Lh)


def scaled_bodies(pi: np.ndarray, mass_factors, inertia_factors) -> np.ndarray:
    """π with body b's mass scaled by ``mass_factors[b]`` and its rotational inertia about its
    centre of mass by ``inertia_factors[b]``, the centres of mass kept: a physical body stays
    physical for positive factors (the inertia's triangle inequalities scale with it)."""
    out = np.array(pi, dtype=float)
    for b in range(out.size // 10):
        p = out[10 * b:10 * b + 10]
        m, c = p[0], p[1:4] / p[0]
        io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
        shift = c @ c * np.eye(3) - np.outer(c, c)
        m2 = mass_factors[b] * m
        io2 = inertia_factors[b] * (io - m * shift) + m2 * shift
        out[10 * b:10 * b + 10] = [m2, *(m2 * c), io2[0, 0], io2[0, 1], io2[1, 1], io2[0, 2],
                                   io2[1, 2], io2[2, 2]]
    return out


def box_guess(robot, mass_factor: float = 0.5) -> np.ndarray:
    """A wrong but physical θ̂(0): every body with ``mass_factor`` times its mass, at its true
    centre of mass, as a uniform-density cube whose side is the distance to the next joint
    (5 cm to 1 m; 10 cm for the last body) — ``I_c = m s²/6 · 1``, positive definite J.

    Returns θ in the robot's parameterization (``full`` and ``payload``: exact; ``masses``:
    ``mass_factor · θ``, since a mass scale keeps each body's shape).
    """
    par = robot.parameterization
    if par.kind == "masses":
        return mass_factor * robot.theta
    model = robot.model
    nb = model.njoints - 1
    pi = np.empty(10 * nb)
    for b in range(nb):
        j = b + 1
        inertia = model.inertias[j]
        children = [k for k in range(1, model.njoints) if model.parents[k] == j]
        side = 0.1 if not children else float(np.clip(
            np.linalg.norm(model.jointPlacements[children[0]].translation), 0.05, 1.0))
        m = mass_factor * float(inertia.mass)
        c = np.asarray(inertia.lever, dtype=float)
        ic = m * side * side / 6.0 * np.eye(3)
        io = ic + m * (c @ c * np.eye(3) - np.outer(c, c))
        pi[10 * b:10 * b + 10] = [m, *(m * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2],
                                  io[1, 2], io[2, 2]]
    theta = par.theta_of(pi)
    return np.concatenate([theta, robot.theta[par.inertial_size:]])
