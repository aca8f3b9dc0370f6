"""Reference trajectories of the closed loop: the swing foot (:class:`SwingRef`) and the quintic of the
weight shift (:func:`quintic`, :func:`poly_eval`)."""

from __future__ import annotations

import numpy as np

__all__ = ["SwingRef", "minjerk", "poly_eval", "quintic"]


def quintic(p0, v0, a0, p1, v1, a1, T):
    """Coefficients of the quintic with the given boundary position/velocity/acceleration on [0, T]."""
    A = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                  [1, T, T**2, T**3, T**4, T**5], [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
                  [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3]], dtype=float)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


def poly_eval(c, t):
    p = sum(c[i] * t**i for i in range(6))
    v = sum(i * c[i] * t ** (i - 1) for i in range(1, 6))
    a = sum(i * (i - 1) * c[i] * t ** (i - 2) for i in range(2, 6))
    return p, v, a


def minjerk(s):
    """b(s) = 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives in s."""
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3)


class SwingRef:
    """Swing-foot reference for both capsule end points.

    Horizontal: p(t) = p0 + (p1 - p0) b(t / (0.85 T)) (min-jerk, arrives a little early so the foot comes
    down vertically), or, when the plan has a ``swing_path``, that path (linear between its knots).  Vertical: z(t) = z0 + (z1 - z0) b(t/T) + h 16 s^2 (1 - s)^2, s = t/T; z1 is a few
    mm below the floor so the foot reaches it by T, and after T the reference keeps descending at
    ``v_down`` until the contact force declares touchdown.
    """

    def __init__(self, ends0: np.ndarray, height: float, z_end: float, v_down: float = 0.3):
        self.p0 = ends0.copy()
        self._p0 = self.p0.tolist()
        self.h = height
        self.z_end = z_end
        self.v_down = v_down

    def __call__(self, t: float, T: float, target_ends, path=None, t_abs: float = 0.0, rel=None):
        """(position, velocity, acceleration) (2, 3) of the two end points at ``t`` into a step of ``T``;
        ``target_ends`` (2, 3): where they land (an array or nested lists)."""
        # Python floats: called at 500 Hz on six numbers, where numpy's per-call cost dominates
        p0 = self._p0
        pos = [[0.0] * 3, [0.0] * 3]
        vel = [[0.0] * 3, [0.0] * 3]
        acc = [[0.0] * 3, [0.0] * 3]
        if path is not None and len(path) >= 2 and t_abs < path[-1, 0]:
            # follow the plan's horizontal path (linear between its knots, as the planner's model moves)
            ts = path[:, 0]
            x = float(np.interp(t_abs, ts, path[:, 1]))
            y = float(np.interp(t_abs, ts, path[:, 2]))
            i = min(max(int(np.searchsorted(ts, t_abs)) - 1, 0), len(ts) - 2)
            dtk = max(ts[i + 1] - ts[i], 1e-6)
            vx = float(path[i + 1, 1] - path[i, 1]) / dtk
            vy = float(path[i + 1, 2] - path[i, 2]) / dtk
            for e, (rx, ry, _) in enumerate(rel.tolist()):
                pos[e][0], pos[e][1], vel[e][0], vel[e][1] = x + rx, y + ry, vx, vy
        else:
            Th = 0.85 * T
            sh = min(max(t / Th, 0.0), 1.0)
            # minjerk(sh), inlined (the same expressions; this runs at 500 Hz)
            b, db, ddb = (10 * sh**3 - 15 * sh**4 + 6 * sh**5, 30 * sh**2 - 60 * sh**3 + 30 * sh**4,
                          60 * sh - 180 * sh**2 + 120 * sh**3)
            if sh >= 1.0:
                db = ddb = 0.0
            tg = target_ends.tolist() if isinstance(target_ends, np.ndarray) else target_ends
            for e in (0, 1):
                for j in (0, 1):
                    dxy = tg[e][j] - p0[e][j]
                    pos[e][j] = p0[e][j] + dxy * b
                    vel[e][j] = dxy * db / Th
                    acc[e][j] = dxy * ddb / (Th * Th)
        s = min(max(t / T, 0.0), 1.0)
        bz, dbz, ddbz = (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4,
                         60 * s - 180 * s**2 + 120 * s**3)  # minjerk(s), inlined
        h = self.h
        bump = 16 * s**2 * (1 - s) ** 2
        dbump = 32 * s * (1 - s) ** 2 - 32 * s**2 * (1 - s)
        ddbump = 32 * (1 - s) ** 2 - 128 * s * (1 - s) + 32 * s**2
        for e in (0, 1):
            if t < T:
                dz = self.z_end - p0[e][2]
                pos[e][2] = p0[e][2] + dz * bz + h * bump
                vel[e][2] = (dz * dbz + h * dbump) / T
                acc[e][2] = (dz * ddbz + h * ddbump) / (T * T)
            else:
                pos[e][2] = self.z_end - self.v_down * (t - T)
                vel[e][2] = -self.v_down
        pva = np.array((pos, vel, acc))  # one array (2, 3) views: a third of the conversions
        return pva[0], pva[1], pva[2]
