"""Baseline planner: ZMP preview control on the linear inverted pendulum (Kajita et al. 2003).

The conventional method the seed argues against: the CoG at a constant height z_c (eq. 3.3
with k = 0), the cart-table model per horizontal axis

    s = [c, ċ, c̈],   s_{k+1} = A s_k + B u_k (u = jerk),   p_k = C s_k = c_k − (z_c / g) c̈_k,

and the optimal preview servo of Katayama et al. (1985): with the tracking error e = p − p_ref,
minimise Σ Q_e e² + R Δu² on the system augmented with the error. The law, in its incremental
form,

    Δu_k = −G_i e_k − G_x Δs_k − Σ_{j=1..N_L} G_d(j) Δp_ref(k + j),

has gains from the discrete algebraic Riccati equation of the augmented system, computed once.
Summed from rest it is Kajita's u_k = −G_i Σ e − G_x s_k − Σ G_d(j) p_ref(k+j) only if the
reference was zero over the whole preview window; the incremental form starts as if the robot
had rested with the first window in view, so a plan that starts with a step in view does not
jolt the CoG at the first tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from zmpwalk.errors import SolverError

__all__ = ["PreviewController", "PreviewGains", "cart_table", "preview_gains"]

GRAVITY = 9.81  # [m/s²]


def cart_table(dt: float, height: float, gravity: float = GRAVITY):
    """(A (3,3), B (3,), C (3,)) of the discrete cart-table model with jerk input."""
    a = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    b = np.array([dt**3 / 6, dt * dt / 2, dt])
    c = np.array([1.0, 0.0, -height / gravity])
    return a, b, c


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the preview servo.

    Attributes:
        dt: Control period [s].
        height: CoG height z_c [m].
        gi: Integral gain G_i.
        gx: State gain G_x, (3,).
        gd: Preview gains G_d(1..N_L), (N_L,).
    """

    dt: float
    height: float
    gi: float
    gx: np.ndarray
    gd: np.ndarray

    @property
    def n_preview(self) -> int:
        return len(self.gd)


def preview_gains(
    dt: float,
    height: float,
    *,
    preview_time: float = 1.6,
    q_error: float = 1.0,
    r_input: float = 1e-6,
    gravity: float = GRAVITY,
) -> PreviewGains:
    """Preview-servo gains for one axis.

    Args:
        dt: Control period [s] (the loop's 2 ms).
        height: CoG height [m].
        preview_time: How far ahead the ZMP reference is used [s] (default 1.6; ≳ 2 √(z/g)
            is needed for the gains to decay).
        q_error / r_input: Weights of the ZMP error and of the jerk increment (default 1 and
            1e-6, Kajita's choice: a larger r smooths the CoG and loosens the ZMP tracking).
    """
    if not (dt > 0 and height > 0 and preview_time >= dt):
        raise SolverError(
            "preview needs dt > 0, height > 0, preview_time ≥ dt; "
            f"got {dt}, {height}, {preview_time}"
        )
    a, b, c = cart_table(dt, height, gravity)
    # Augmented state [e_k, Δs_k]: e_{k+1} = e_k + C A Δs_k + C B Δu_k.
    aa = np.zeros((4, 4))
    aa[0, 0] = 1.0
    aa[0, 1:] = c @ a
    aa[1:, 1:] = a
    bb = np.concatenate([[c @ b], b])[:, None]
    qq = np.diag([q_error, 0.0, 0.0, 0.0])
    rr = np.array([[r_input]])
    p = scipy.linalg.solve_discrete_are(aa, bb, qq, rr)
    scale = 1.0 / (r_input + (bb.T @ p @ bb)[0, 0])
    k = scale * (bb.T @ p @ aa)[0]
    gi, gx = k[0], k[1:]
    ac = aa - bb @ k[None, :]
    n = round(preview_time / dt)
    gd = np.empty(n)
    x = -ac.T @ p @ np.array([1.0, 0.0, 0.0, 0.0])
    gd[0] = -gi
    for j in range(1, n):
        gd[j] = scale * (bb.T @ x)[0]
        x = ac.T @ x
    return PreviewGains(dt=dt, height=height, gi=float(gi), gx=gx, gd=gd)


class PreviewController:
    """The preview servo on both horizontal axes.

    ``step(zmp_future)`` takes the ZMP reference at the next N_L ticks, (N_L, 2), and returns
    the CoG state [c, ċ, c̈] per axis, (2, 3), after one period, and the model ZMP, (2,).
    """

    def __init__(self, gains: PreviewGains, com_xy, zmp_xy=None):
        self.gains = gains
        self.a, self.b, self.c = cart_table(gains.dt, gains.height)
        self.state = np.zeros((2, 3))  # rows x, y: [c, ċ, c̈]
        self.state[:, 0] = np.asarray(com_xy, dtype=float)
        self._prev_state = self.state.copy()
        self._prev_ref: np.ndarray | None = None
        self.u = np.zeros(2)  # jerk per axis [m/s³]

    def zmp(self) -> np.ndarray:
        """Model ZMP of the current state, (2,)."""
        return self.state @ self.c

    def step(self, zmp_future) -> tuple[np.ndarray, np.ndarray]:
        ref = np.asarray(zmp_future, dtype=float)
        g = self.gains
        if ref.shape != (g.n_preview + 1, 2):
            raise SolverError(
                f"preview needs the reference at N_L + 1 = {g.n_preview + 1} ticks (now and "
                f"ahead), got {ref.shape}"
            )
        if self._prev_ref is None:
            self._prev_ref = ref.copy()  # the robot has rested with this preview in view
        # Incremental law (Katayama): Δu = −G_i e − G_x Δs − Σ G_d(j) Δp_ref(k + j).
        du = (
            -g.gi * (self.zmp() - ref[0])
            - (self.state - self._prev_state) @ g.gx
            - g.gd @ (ref[1:] - self._prev_ref[1:])
        )
        self._prev_state = self.state.copy()
        self._prev_ref = ref.copy()
        self.u = self.u + du
        self.state = self.state @ self.a.T + np.outer(self.u, self.b)
        return self.state.copy(), self.zmp()
