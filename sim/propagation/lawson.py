"""One step of the integrating-factor (Lawson) RK4 of :mod:`sim.propagation.mean`, for the eccentricity vector.

:class:`Frame` is the step's frame rotating with the J2 apsidal rate about the frozen point (so the
rotation is exact whatever the step); :class:`Dense` is the step's cubic Hermite interpolant in that
frame, rotated back, with the bisection that locates a perigee-floor crossing (see "Integration" in
:mod:`sim.propagation.mean`).
"""

from __future__ import annotations

import numpy as np


class Frame:
    """The frame of one step for the eccentricity vector: rotating at ``w`` (m,) rad/s about ``centre``
    (m, 2); ``z = R(-w tau) (E - centre)``, other elements unchanged."""

    def __init__(self, w, centre):
        self.w, self.centre = w, centre

    def turn(self, tau):
        return np.cos(self.w * tau), np.sin(self.w * tau)

    def to_rotating(self, y, turn):
        z = y.copy()
        dx, dy = y[:, 1] - self.centre[:, 0], y[:, 2] - self.centre[:, 1]
        c, s = turn if turn is not None else (1.0, 0.0)
        z[:, 1], z[:, 2] = c * dx + s * dy, c * dy - s * dx
        return z

    def to_inertial(self, z, turn):
        y = z.copy()
        c, s = turn
        y[:, 1] = self.centre[:, 0] + c * z[:, 1] - s * z[:, 2]
        y[:, 2] = self.centre[:, 1] + s * z[:, 1] + c * z[:, 2]
        return y

    def derivative(self, y, f, turn):
        """``dz/dtau = R(-w tau) (dE/dt - i w (E - centre))`` with the other rates unchanged."""
        g = f.copy()
        dx = f[:, 1] + self.w * (y[:, 2] - self.centre[:, 1])
        dy = f[:, 2] - self.w * (y[:, 1] - self.centre[:, 0])
        c, s = turn if turn is not None else (1.0, 0.0)
        g[:, 1], g[:, 2] = c * dx + s * dy, c * dy - s * dx
        return g


class Dense:
    """Cubic Hermite interpolant of one step in the rotating frame, ``z(s) = z0 + s d + s (1 - s)^2 p +
    s^2 (1 - s) q`` with ``d = z1 - z0``, ``p = h z0' - d``, ``q = d - h z1'`` (s = (t - t0) / h)."""

    def __init__(self, frame, z0, z1, hg0, hg1, t0, h):
        d = z1 - z0
        self.coef = np.stack([z0, d, hg0 - d, d - hg1], axis=0)  # (4, m, 6)
        self.frame, self.t0, self.h = frame, t0, h

    def at(self, t_j):
        """(q, m, 6) elements at times ``t_j`` (q,) inside the step."""
        s = (t_j - self.t0) / self.h
        u = 1.0 - s
        basis = np.stack([np.ones_like(s), s, s * u * u, s * s * u], axis=1)  # (q, 4)
        m = self.coef.shape[1]
        z = (basis @ self.coef.reshape(4, 6 * m)).reshape(s.size, m, 6)
        ang = (t_j - self.t0)[:, None] * self.frame.w
        c, sn = np.cos(ang), np.sin(ang)
        zx, zy = z[:, :, 1].copy(), z[:, :, 2]
        z[:, :, 1] = self.frame.centre[:, 0] + c * zx - sn * zy
        z[:, :, 2] = self.frame.centre[:, 1] + sn * zx + c * zy
        return z

    def _perigee_m(self, rows, s, re_m):
        u = 1.0 - s
        basis = np.stack([np.ones_like(s), s, s * u * u, s * s * u], axis=0)[:, :, None]  # (4, r, 1)
        z = (self.coef[:, rows, :3] * basis).sum(axis=0)
        ang = self.frame.w[rows] * s * self.h
        c, sn = np.cos(ang), np.sin(ang)
        ex = self.frame.centre[rows, 0] + c * z[:, 1] - sn * z[:, 2]
        ey = self.frame.centre[rows, 1] + sn * z[:, 1] + c * z[:, 2]
        return z[:, 0] * (1.0 - np.hypot(ex, ey)) - re_m

    def crossing_s(self, rows, floor_m, re_m):
        """Times (r,) at which rows' interpolated mean perigee altitude first falls to ``floor_m`` (bisection)."""
        lo, hi = np.zeros(rows.size), np.ones(rows.size)
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            below = self._perigee_m(rows, mid, re_m) < floor_m
            hi = np.where(below, mid, hi)
            lo = np.where(below, lo, mid)
        return self.t0 + hi * self.h
