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
        # Python floats, unrolled: called at 500 Hz on six numbers, where numpy's per-call cost and the
        # interpreter's loop overhead dominate (every expression is the one of the docstring's formulas,
        # evaluated in the same order)
        (x0, y0, z0), (x1, y1, z1) = self._p0
        ax0 = ay0 = ax1 = ay1 = 0.0
        if path is not None and len(path) >= 2 and t_abs < path[-1, 0]:
            # follow the plan's horizontal path (linear between its knots, as the planner's model moves)
            ts = path[:, 0]
            x = float(np.interp(t_abs, ts, path[:, 1]))
            y = float(np.interp(t_abs, ts, path[:, 2]))
            i = min(max(int(np.searchsorted(ts, t_abs)) - 1, 0), len(ts) - 2)
            dtk = max(ts[i + 1] - ts[i], 1e-6)
            vx0 = vx1 = float(path[i + 1, 1] - path[i, 1]) / dtk
            vy0 = vy1 = float(path[i + 1, 2] - path[i, 2]) / dtk
            (rx0, ry0, _), (rx1, ry1, _) = rel.tolist()
            px0, py0, px1, py1 = x + rx0, y + ry0, x + rx1, y + ry1
        else:
            Th = 0.85 * T
            sh = min(max(t / Th, 0.0), 1.0)
            sh2, sh3, sh4 = sh**2, sh**3, sh**4
            b = 10 * sh3 - 15 * sh4 + 6 * sh**5  # minjerk(sh)
            if sh >= 1.0:
                db = ddb = 0.0
            else:
                db, ddb = 30 * sh2 - 60 * sh3 + 30 * sh4, 60 * sh - 180 * sh2 + 120 * sh3
            (tx0, ty0, *_), (tx1, ty1, *_) = target_ends.tolist() if isinstance(target_ends, np.ndarray) else target_ends
            dx0, dy0, dx1, dy1 = tx0 - x0, ty0 - y0, tx1 - x1, ty1 - y1
            px0, py0, px1, py1 = x0 + dx0 * b, y0 + dy0 * b, x1 + dx1 * b, y1 + dy1 * b
            vx0, vy0, vx1, vy1 = dx0 * db / Th, dy0 * db / Th, dx1 * db / Th, dy1 * db / Th
            Th2 = Th * Th
            ax0, ay0, ax1, ay1 = dx0 * ddb / Th2, dy0 * ddb / Th2, dx1 * ddb / Th2, dy1 * ddb / Th2
        if t < T:
            s = min(max(t / T, 0.0), 1.0)
            s2, s3, s4 = s**2, s**3, s**4
            bz, dbz, ddbz = 10 * s3 - 15 * s4 + 6 * s**5, 30 * s2 - 60 * s3 + 30 * s4, 60 * s - 180 * s2 + 120 * s3
            h, u = self.h, 1 - s
            hb = h * (16 * s2 * u**2)  # the clearance bump and its derivatives
            hdb = h * (32 * s * u**2 - 32 * s2 * u)
            hddb = h * (32 * u**2 - 128 * s * u + 32 * s2)
            dz0, dz1 = self.z_end - z0, self.z_end - z1
            pz0, pz1 = z0 + dz0 * bz + hb, z1 + dz1 * bz + hb
            vz0, vz1 = (dz0 * dbz + hdb) / T, (dz1 * dbz + hdb) / T
            TT = T * T
            az0, az1 = (dz0 * ddbz + hddb) / TT, (dz1 * ddbz + hddb) / TT
        else:
            pz0 = pz1 = self.z_end - self.v_down * (t - T)
            vz0 = vz1 = -self.v_down
            az0 = az1 = 0.0
        pva = np.array((((px0, py0, pz0), (px1, py1, pz1)), ((vx0, vy0, vz0), (vx1, vy1, vz1)),
                        ((ax0, ay0, az0), (ax1, ay1, az1))))  # one array, three (2, 3) views of it
        return pva[0], pva[1], pva[2]
