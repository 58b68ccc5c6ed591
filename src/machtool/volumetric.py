"""Volumetric error twist (Givi 2015, Eq. 3-6, 3-11 .. 3-15), vectorised.

The volumetric error HTM ``^DCL T_t'`` (Eq. 3-6) is reported as the twist
``τv = [EXV EYV EZV EAV EBV ECV]`` (Eq. 3-12):

- **exact** extraction (Eq. 3-11): translation, and roll-pitch-yaw angles with
  ``R = R_z(ECV) R_y(EBV) R_x(EAV)`` — the URDF / Pinocchio rpy convention;
- **small-angle** extraction (Eq. 3-13): translation, and the skew-symmetric part of ``R``,
  ``EAV = (R32 − R23)/2``, ``EBV = (R13 − R31)/2``, ``ECV = (R21 − R12)/2``; it agrees with the
  exact form to second order in the angles.

Arrays here use the component-major layout of :mod:`machtool.machine.batch`: rotations are
``(3, 3, N)`` and vectors ``(3, N)``, so that every component is a contiguous array. The
single-point Pinocchio path (:class:`machtool.machine.Machine`) uses ``pinocchio.rpy`` and is the
reference these functions are tested against.
"""

from __future__ import annotations

import numpy as np

#: Names of the twist components, in order (Eq. 3-12).
TWIST_NAMES = ("EXV", "EYV", "EZV", "EAV", "EBV", "ECV")


def rpy_from_rotations(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw angles of rotation matrices (Eq. 3-11).

    Args:
        R: Rotations, shape (3, 3, N).

    Returns:
        ``(roll, pitch, yaw)`` [rad], shape (3, N), with ``R = R_z(yaw) R_y(pitch) R_x(roll)``,
        pitch in [−π/2, π/2] (as ``pinocchio.rpy.matrixToRpy`` away from gimbal lock).
    """
    roll = np.arctan2(R[2, 1], R[2, 2])
    pitch = np.arctan2(-R[2, 0], np.hypot(R[2, 1], R[2, 2]))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.stack((roll, pitch, yaw))


def small_angle_from_rotations(R: np.ndarray) -> np.ndarray:
    """Small-angle rotation components (Eq. 3-13): the axial vector of ``(R − Rᵀ)/2``.

    Args:
        R: Rotations, shape (3, 3, N).

    Returns:
        ``(EAV, EBV, ECV)`` [rad], shape (3, N).
    """
    return 0.5 * np.stack((R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]))


def rpy_rates_from_angular_velocity(rpy: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw rates producing an angular velocity expressed in the base frame.

    Inverse of ``ω = E(rpy) · d(rpy)`` with ``E`` the base-frame ("WORLD") rpy Jacobian of
    ``pinocchio.rpy.computeRpyJacobian``.

    Args:
        rpy: Angles [rad], shape (3, N).
        omega: Angular velocities (or derivatives) in the base frame, shape (3, N, ...) — any
            trailing dimensions broadcast (e.g. one per Jacobian column).

    Returns:
        Rates, the shape of ``omega``.
    """
    extra = (slice(None),) + (None,) * (omega.ndim - 2)
    pitch, yaw = rpy[1][extra], rpy[2][extra]
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    w1, w2, w3 = omega[0], omega[1], omega[2]
    u1 = cy * w1 + sy * w2
    roll_rate = u1 / cp
    pitch_rate = cy * w2 - sy * w1
    yaw_rate = w3 + sp * roll_rate
    return np.stack((roll_rate, pitch_rate, yaw_rate))


def twist_from_pose(R: np.ndarray, p: np.ndarray, *, small_angle: bool = False) -> np.ndarray:
    """Volumetric error twist of error HTMs ``^DCL T_t'``.

    Args:
        R: Rotations, shape (3, 3, N).
        p: Translations [m], shape (3, N).
        small_angle: Use Eq. 3-13 instead of the exact Eq. 3-11.

    Returns:
        ``τv`` [m, rad], shape (N, 6), columns :data:`TWIST_NAMES`.
    """
    angles = small_angle_from_rotations(R) if small_angle else rpy_from_rotations(R)
    return np.concatenate((p, angles)).T
