"""Quadruped trot and crawl controller: the planner every tick, then floating-base computed
torque on point feet (the seed's Fig. 10 and §3.4.2 applied to a quadruped).

The same two blocks as the biped's (:mod:`zmpwalk.walking`): the RHC
(:class:`~zmpwalk.planner.RhcPlanner`) re-plans the CoG and the ZMP from the measured CoM
every tick, with the gait's ZMP target along the horizon (:class:`~zmpwalk.gait.TrotGait`: in a
trot the ZMP runs along the stance diagonal from its crossing with the previous diagonal to its
crossing with the next one, Fig. 11; in a crawl it rests at the incentre of the support
triangle); the tracking layer turns the plan into torques. What differs is the contact: point
feet carry forces only, so the ground wrench is three forces per stance foot, and the ZMP they
make is Σ f_z p / Σ f_z: on a diagonal it lies on the segment whatever the split, and the plan
must keep it there (the CoM moves so that the ZMP it needs is on the segment).

Each tick, one weighted least-squares problem in y = (q̈, f), f the stance feet's forces
(world frame, at the contact points, the lowest points of the foot spheres):

- the 6 floating-base rows of M q̈ + h = Sᵀτ + J_cᵀ f and the stance feet's contact points
  still (J_c q̈ + J̇_c q̇ = −k v_c): heavily weighted (equalities in effect);
- the ground force Σf = m (c̈_des + g) (the planner's CoG acceleration), heavily weighted;
- each foot's horizontal force its share of the total (the same ratio to its vertical
  force for every foot: no internal forces; soft, see ``w_tangent``);
- the forces' CoP at the reference ZMP, projected onto the support (the diagonal segment, the
  triangle or the four-foot quadrilateral) so that the rows are consistent;
- each swing foot on its path (minimum-jerk from lift-off to the planned foothold, apex
  ``swing_height`` · sin²(π s)), a planned stance foot that has not landed yet descending; the
  trunk level with the gait's heading; the joints towards the standing posture (light); small
  forces (regularisation).

τ = the joint rows of M q̈ + h − q_passive − J_cᵀ f, clipped to the motors' limits
(:func:`zmpwalk._walking_kernels.torques`). The controller reads only qpos and qvel of the
plant and computes with its own model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from zmpwalk._jacobian_kernels import model_tables
from zmpwalk._planner_kernels import line_params
from zmpwalk._quadruped_kernels import line_zmp, pair_swing_tasks, point_frames, swing_rows
from zmpwalk._walking_kernels import POINT_FOOT_GAIN_FIELDS, control_point_feet
from zmpwalk.gait import QUADRUPED_FEET, TrotGait, TrotPhase, phase_span
from zmpwalk.leg_planner import (
    LegGeometry,
    SwingLegRhc,
    SwingLegSettings,
    leg_path,
)
from zmpwalk.models.point_mass import LINE_PARAMS, SPATIAL_PARAMS, point_mass_3d_line
from zmpwalk.ocp import compile_ocp
from zmpwalk.planner import RhcPlanner
from zmpwalk.robot import Robot, contact_geom
from zmpwalk.solvers import CGMRES
from zmpwalk.solvers.base import CompiledParams, _node_times
from zmpwalk.tracking import PostureReference, TrackingOutput
from zmpwalk.walking import _blend, control_kinematics, feet_in_contact, held_feet, lumped_leg

__all__ = ["LinePlanner", "QuadrupedController", "QuadrupedGains", "quadruped_controller"]


LINE_ALONG = 3000.0  # [1/m²] the ZMP's weight along a diagonal (the biped's isotropic one)
# [m] how far under the ground the swing-leg RHC's paths end. The RHC's feet trail their paths
# by about a millimetre at touchdown: the pair landed just after its phase ended, when the
# other pair had already lifted, and took the trunk's weight at once (111 N at contact, the
# foot sinking 1 cm, a calf on the ground); aimed 3 mm under, they land on time (88 N, as
# the paths' 75 N) and sink 6 mm, as on the paths
TOUCHDOWN_DEPTH = 0.003
# [updates] a block-Jacobi factorisation serves (both of the trot's RHCs): factored every
# fourth update (8 ms), their residuals the same to 3 digits (median, p99) on every bundled
# trot, push and crawl, their updates ~6 us a tick shorter
REFACTOR_EVERY = 4


@dataclass(frozen=True)
class QuadrupedGains:
    """Gains and task weights of the quadruped controller.

    Attributes:
        swing_omega: Bandwidth of the swing feet's PD [rad/s] (critically damped).
        trunk_omega: Bandwidth of the trunk orientation's PD [rad/s].
        posture_omega: Bandwidth of the joint-posture regularisation [rad/s].
        stance_damping: k [1/s] of the stance feet's velocity correction.
        com_omega: Bandwidth of the CoM feedback [rad/s] (preview baseline only: the RHC
            re-plans from the measured state instead).
        w_force_xy: Weight of the horizontal ground force towards m c̈_xy of the plan (soft:
            on a diagonal the ground cannot make a moment about the support line, so the
            trunk's orientation there comes from tilting the force; the RHC re-plans the CoM
            from what results).
        w_tangent: Weight of each foot's horizontal force towards its share of the total
            (f_xy,j = f_z,j · F_xy / F_z: every foot at the same friction ratio, no internal
            forces), soft so that the trunk can still draw yaw moments from them.
        w_hard / w_force / w_cop / w_swing / w_trunk / w_posture / w_force_reg: task weights.
    """

    swing_omega: float = 40.0
    trunk_omega: float = 20.0
    posture_omega: float = 5.0
    stance_damping: float = 20.0
    com_omega: float = 6.0
    w_hard: float = 1e3
    w_force: float = 1e3
    w_force_xy: float = 20.0
    w_cop: float = 1e3
    w_swing: float = 30.0
    w_trunk: float = 3.0
    w_posture: float = 0.3
    w_tangent: float = 10.0
    w_force_reg: float = 0.05


class LinePlanner(RhcPlanner):
    """The RHC of :class:`~zmpwalk.planner.RhcPlanner` with the ZMP held to the support line.

    On a diagonal the ZMP of point feet can only be on the segment between them; a planner that
    believes it free plans ZMPs across the line that no force can make, and the CoM drifts
    where the plan does not expect. This one solves :func:`point_mass_3d_line`: the ZMP is the
    gait's target plus s along the stance diagonal (a trot's two-foot phases: nothing across
    it), or plus (s, e) in the plane (three- and four-foot phases), so the plan corrects the
    CoM with ZMP motion along the line, and over the next diagonal (about 60° to this one)
    across it. The line's direction, the freedom across it and the target's corners are
    blended over one stage around each switch: every switch lies on the stage grid, so a
    parameter that jumps (or a rate that kinks) when the nodes cross it would jolt the
    continuation at every crossing.

    Args:
        track: The gait's ZMP target; gait: the gait (its phases give the lines).
        along: The ZMP's weight along the line [1/m²] (and in the plane off the diagonals: the
            planner's isotropic one, ``weights.zmp``).
        Others as :class:`~zmpwalk.planner.RhcPlanner`.
    """

    def __init__(self, track, gait: TrotGait, *, along: float, **kwargs):
        # the 3D planner's settings and weights; its solver is replaced below (the kernels of
        # point_mass_3d are compiled once per process and shared)
        super().__init__(track, **kwargs)
        definition = point_mass_3d_line(height=self.height.walk)
        self.ocp = compile_ocp(definition)
        idx = {n: i for i, n in enumerate(LINE_PARAMS)}
        spatial = {n: i for i, n in enumerate(SPATIAL_PARAMS)}
        base = np.asarray(definition.default_params, dtype=float).copy()
        for name, i in idx.items():  # the CoG's references and weights as the 3D planner's
            if name in spatial and not name.endswith(("u_zmp_x", "u_zmp_y")):
                base[i] = self._base[spatial[name]]
        base[idx["r_s"]] = along
        base[idx["r_e"]] = self._base[spatial["r_u_zmp_x"]]
        self._base = base
        self._il = np.array([idx[n] for n in ("line_ax", "line_ay", "line_dx", "line_dy",
                                               "line_m")])  # fmt: skip
        self._ixf = np.array([idx["xf_x"], idx["xf_y"]])
        self._iz = idx["xf_z"]
        # the tables, every 1 ms: the target, the line's direction (forward along the heading)
        # and the freedom across it (0 on a diagonal, 1 elsewhere), blended over one stage
        grid = np.arange(track.t[0], track.t[-1] + 1e-3, 1e-3)
        line = np.empty((len(grid), 3))
        for k, tk in enumerate(grid):
            phase = gait.phase_at(float(tk))
            heading = np.array([math.cos(phase.heading), math.sin(phase.heading)])
            if len(phase.stance) == 2:
                d = phase.foot(phase.stance[0]) - phase.foot(phase.stance[1])
                d /= np.linalg.norm(d)
                line[k] = (*(d if d @ heading >= 0 else -d), 0.0)
            else:
                line[k] = (*heading, 1.0)
        width = max(1, round(self.solver.horizon(0.0) / self.solver.n_div / 1e-3)) | 1
        kernel = np.ones(width) / width

        def smooth(column):
            padded = np.pad(column, width // 2, mode="edge")
            return np.ascontiguousarray(np.convolve(padded, kernel, "valid"))

        tables = [smooth(np.interp(grid, track.t, c)) for c in track.xy.T]
        tables += [smooth(c) for c in line.T]
        self._t0 = float(grid[0])
        self._table = np.stack(tables, axis=-1)  # (G, 5) on the uniform 1 ms grid
        self._rows = self._table.tolist()  # the same, for one row at a time
        h = self.height
        self._line_args = (self._base, self._t0, self._table, self._il, self._ixf, self._iz,
                           h.stand, h.walk, h.ramp_end)  # fmt: skip
        old = self.solver  # the same solver settings, on the line model
        self.solver = CGMRES(
            self.ocp, old.horizon, n_div=old.n_div, dt=old.dt, zeta=old.zeta,
            gmres_iterations=old.kmax, preconditioner="block-jacobi",
            refactor_every=REFACTOR_EVERY,
            params=CompiledParams(line_params, lambda: self._line_args),  # called in its update
        )  # fmt: skip

    def _params(self, times) -> NDArray[np.float64]:
        """(K, np) stage parameters at times (K,): the line in its columns (point a, the
        target; unit direction d; freedom m: the tables interpolated linearly, d
        renormalised), its point as the CoG target, the height profile (one compiled call:
        :func:`zmpwalk._planner_kernels.line_params`)."""
        return line_params(np.asarray(times, dtype=float), *self._line_args)

    def predict(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The plan over the horizon: CoM (N+1, 3) in the world frame and ZMP (N, 2) [m]
        (:func:`~zmpwalk._quadruped_kernels.line_zmp` on the stages' lines)."""
        states, inputs = self.solver.predicted(t, self._state)
        com = states[:, :3].copy()
        com[:, 2] += self.ground
        # the stages' lines, at the solver's own node times
        params = self._params(_node_times(t, self.solver.horizon(t), inputs.shape[0]))
        return com, line_zmp(params, self._il, inputs[:, 3], inputs[:, 4])

    def _input_zmp(self, t: float, s: float, e: float) -> NDArray[np.float64]:
        """(2,) the ZMP a + s d + m e n on the line at t of the first input's (s, e)."""
        # the line at t (_params' interpolation) and the ZMP (line_zmp's) in floats: on one row,
        # numpy's per-call cost was most of this update's own time
        rows = self._rows
        pos = min(max((t - self._t0) / 1e-3, 0.0), len(rows) - 1.0)
        i = min(int(pos), len(rows) - 2)
        w = pos - i
        u = 1.0 - w
        (a0, a1, a2, a3, a4), (b0, b1, b2, b3, b4) = rows[i], rows[i + 1]
        ax, ay = u * a0 + w * b0, u * a1 + w * b1
        dx, dy, m = u * a2 + w * b2, u * a3 + w * b3, u * a4 + w * b4
        norm = math.hypot(dx, dy)
        dx, dy = dx / norm, dy / norm
        return np.array([ax + s * dx - m * e * dy, ay + s * dy + m * e * dx])


class QuadrupedController:
    """Planner + floating-base computed torque for a point-foot quadruped (module docstring).

    Args:
        robot: The controller's robot model (nominal).
        stance_qpos: (nq,) the starting posture; its joints are the posture the regularisation
            pulls towards.
        gait: The trot or crawl plan, in the world frame of the start.
        planner: A :class:`~zmpwalk.planner.RhcPlanner` (or the preview baseline).
        control_period: Period of :meth:`update` calls [s].
        ground: Ground height [m] (flat).
        swing_rhc: The seed's swing-leg RHC with the trot's swinging pair appended (front leg,
            then rear leg): their sagittal motion; None: the swing feet follow their paths.
    """

    def __init__(
        self,
        robot: Robot,
        stance_qpos: NDArray,
        gait: TrotGait,
        planner,
        *,
        control_period: float,
        ground: float = 0.0,
        gains: QuadrupedGains = QuadrupedGains(),
        swing_rhc: SwingLegRhc | None = None,
    ):
        self.robot = robot
        self.gait = gait
        self.planner = planner
        self.gains = gains
        self.period = float(control_period)
        self.ground = float(ground)
        model = robot.model
        idx = robot.index
        self._data = mujoco.MjData(model)
        self._q_nom = np.asarray(stance_qpos, dtype=float)[idx.actuator_qpos].copy()
        self._stance_qpos = np.asarray(stance_qpos, dtype=float).copy()
        self.mass = robot.total_mass()
        self.gravity = float(np.linalg.norm(model.opt.gravity))
        self._foot = {name: robot.description.leg_index(name) for name in QUADRUPED_FEET}
        self._name = {k: name for name, k in self._foot.items()}
        nv, nf = model.nv, idx.nfeet
        self._mass = np.zeros((nv, nv))
        # every Jacobian of the tick, row blocks of one array that _points fills in one
        # compiled call (_quadruped_kernels.point_frames, MuJoCo's bit for bit): the feet's J and
        # J̇ at their contact points, the trunk's rotational J and J̇, the CoM's J, and the
        # swinging pair's hips' J and J̇ and feet's J (see below)
        self._jacobian_rows = np.zeros((6 * nf + 9 + 18, nv))
        blocks = np.split(self._jacobian_rows, np.cumsum([3 * nf, 3 * nf, 3, 3, 3]))
        self._jac, self._jac_dot, self._trunk_jr, self._trunk_jrd, self._jcom, pair_rows = blocks
        self._contact_geoms = np.asarray(idx.contact_geoms, dtype=np.int64)
        self._radius = model.geom_size[self._contact_geoms, 0].copy()
        self._nfeet = nf
        self._nu_nv = (len(idx.actuator_dof), nv)  # the torques' and q̈'s sizes
        # views made once (each attribute access of an MjData array makes a new one): the
        # state, the trunk's rotation and the CoM
        data = self._data
        self._qpos, self._qvel, self._qfrc_bias = data.qpos, data.qvel, data.qfrc_bias
        self._trunk_xmat = data.xmat[idx.trunk_body]
        self._com = data.subtree_com[idx.base_body]
        self._damping = model.dof_damping
        # the Jacobians' requests (a body, then the first row of each block it fills, -1 none;
        # _frame_requests[pair] with the pair's) and their points, the feet's contact points
        # first
        feet = [(idx.foot_bodies[k], 3 * k, -1, 3 * nf + 3 * k, -1, -1) for k in range(nf)]
        common = [*feet, (idx.trunk_body, -1, 6 * nf, -1, 6 * nf + 3, -1),
                  (idx.base_body, -1, -1, -1, -1, 6 * nf + 6)]  # fmt: skip
        self._request_points = np.zeros((nf + 6, 3))
        self._contact_points = self._request_points[:nf]
        self._jacobian_model = model_tables(model)
        self._jacobian_data = (data.cdof, data.cdof_dot, data.cvel, data.subtree_com,
                               data.xipos)  # fmt: skip
        # point_frames' arguments that are the same arrays every tick, before and after the
        # pair's: the contact geoms' centres, the bodies' origins; the requests' points and
        # rows, the Jacobians' tables and MjData arrays, M's nonzeros and their layout
        # (mj_fullM's: rows' first entries and counts, columns), the dense M it fills, the
        # CoM (MjData's), its J and the joint velocities
        m_sparsity = np.concatenate([model.M_rowadr, model.M_rownnz,
                                     model.M_colind]).astype(np.int64)  # fmt: skip
        self._frame_head = (data.geom_xpos, self._contact_geoms, self._radius, data.xpos)
        self._frame_tail = (self._request_points, self._jacobian_rows, *self._jacobian_model,
                            *self._jacobian_data, data.M, m_sparsity, self._mass, self._com,
                            self._jcom, self._qvel)  # fmt: skip
        # per foot its J and J̇ rows
        self._jac_views = [(self._jac[3 * k : 3 * k + 3], self._jac_dot[3 * k : 3 * k + 3])
                           for k in range(nf)]  # fmt: skip
        # per phase: the planned stance feet, each swing foot's foothold (the next phase's
        # position of it), the swinging diagonal pair and (start, duration, heading, the next
        # phase's heading) [s, s, rad, rad], looked up every tick
        phases = gait.phases
        after = [*phases[1:], phases[-1]]
        self._planned = [tuple(self._foot[n] for n in p.stance) for p in phases]
        self._footholds = [{n: tuple(float(v) for v in a.foot(n)) for n in p.swing}
                           for p, a in zip(phases, after, strict=True)]  # fmt: skip
        self._pairs = [_swinging_pair(p) for p in phases]
        # per swinging pair (None: none) point_frames' pair's hips' and feet's bodies (2, 2)
        # (hip/foot, slot; (0, 2): none) and requests; without the swing-leg RHC, every pair's
        # are None's (below, the pairs' own)
        none = (np.zeros((0, 2), dtype=np.int64), np.array(common, dtype=np.int64))
        self._frame_requests = dict.fromkeys([None, *self._pairs], none)
        self._timing = [(p.start, p.duration, p.heading, a.heading)
                        for p, a in zip(phases, after, strict=True)]  # fmt: skip
        self._phase_starts = [p.start for p in phases]
        self._phase_index = 0
        self._phase_window = (math.inf, math.inf)  # where _phase_index holds (none yet)
        self._feet_of: dict[tuple[int, tuple[int, ...]], tuple] = {}  # see _feet
        self._is_ground = np.zeros(model.ngeom, dtype=bool)
        self._is_ground[list(idx.ground_geoms)] = True
        self._foot_of_geom = np.asarray(idx.foot_of_body, dtype=np.int64)[model.geom_bodyid]
        self._held: tuple[int, ...] = tuple(range(nf))
        # the contact test's kernel compiled (or loaded from numba's cache) now: its first use
        # is the first landing, inside the loop's clock
        data.qpos[:] = stance_qpos
        mujoco.mj_kinematics(model, data)
        self._in_contact()
        # each foot's lift-off point (x, y, z) [m] and the start of the phase it is of (NaN:
        # none yet), which swing_rows sets at a swing's first tick
        self._lift_offs = np.zeros((nf, 3))
        self._lift_times = np.full(nf, np.nan)
        # the swinging pair's paths for the swing-leg RHC: (phase start, leg_path rows)
        self._pair_paths: tuple = (math.nan, None)
        gain_row = np.array([getattr(gains, f) for f in POINT_FOOT_GAIN_FIELDS], dtype=float)
        # control_point_feet's arguments that are the same objects every tick (the arrays
        # refilled in place), before and after the tick's own: one tuple each instead of
        # some twenty attribute reads a tick
        self._kernel_head = (
            self._mass, self._qfrc_bias, self._damping, self._qvel, self._qpos, idx.base_dof,
            idx.actuator_dof, idx.actuator_qpos, self._q_nom, self._jac, self._jac_dot,
            self._trunk_jr, self._trunk_jrd, self._contact_points,
        )  # fmt: skip
        self._kernel_tail = (self.ground, self.mass, self.gravity, gain_row, idx.actuator_gear,
                             idx.ctrl_low, idx.ctrl_high)  # fmt: skip
        # the plant's state views (each attribute access of an MjData array makes a new
        # one), taken at the first update from the plant it is given
        self._plant: tuple = (None, None, None)
        self.last_plan = None
        self.swing_rhc = swing_rhc
        if swing_rhc is not None:
            # the pair's hips (the hip flexion axes) and feet (bodies): positions (hip/foot,
            # slot, 3) and position Jacobians (hip/foot, slot, 3, nv), the hips' J̇ (slot, 3,
            # nv); (hip/foot, slot) first so that the hips, then the feet, are the rows
            # measure_jacobians reads (the last requests' points and rows of the Jacobians)
            self._pair_pos = self._request_points[nf + 2 :].reshape(2, 2, 3)
            self._pair_jacs = pair_rows[:12].reshape(2, 2, 3, nv)
            self._pair_points = self._pair_pos.reshape(4, 3)  # the same, as measure_jacobians'
            self._pair_point_jacs = self._pair_jacs.reshape(4, 3, nv)
            self._hip_jac_dots = pair_rows[12:].reshape(2, 3, nv)
            # pair_swing_tasks' arguments that are the same arrays every tick: the legs'
            # columns of the swing-leg model and links (fixed at its construction), and the
            # tracker's rows and points
            self._swing_columns = swing_rhc.task_columns
            self._swing_rows = (self._jac, self._jac_dot, self._pair_jacs[0], self._hip_jac_dots,
                                self._qvel, self._contact_points)  # fmt: skip
            # per leg: its hip pitch joint's body, its foot body and the foot's contact geom
            # (the foot's centre is the sphere's, which need not be the foot body's origin)
            legs = {
                leg.name: (model.jnt_bodyid[model.joint(leg.hip_pitch).id], idx.foot_bodies[k],
                           idx.contact_geoms[k])
                for k, leg in enumerate(robot.description.legs)
            }  # fmt: skip
            # per pair (front, rear): its hips' bodies and feet's contact geoms (hip/foot,
            # slot) to gather the positions, and its requests: each hip's J and J̇ at its
            # body's origin, then each foot's J at its sphere's centre
            first = 6 * nf + 9  # _pair_jacs' first row, then _hip_jac_dots'
            for pair in set(self._pairs) - {None}:
                hips = [(legs[n][0], first + 3 * k, -1, first + 12 + 3 * k, -1, -1)
                        for k, n in enumerate(pair)]  # fmt: skip
                pair_feet = [(legs[n][1], first + 6 + 3 * k, -1, -1, -1, -1)
                             for k, n in enumerate(pair)]  # fmt: skip
                requests = np.array([*common, *hips, *pair_feet], dtype=np.int64)
                bodies = np.array([[legs[n][0] for n in pair], [legs[n][2] for n in pair]],
                                  dtype=np.int64)  # fmt: skip
                self._frame_requests[pair] = (bodies, requests)

    @property
    def stance_qpos(self) -> NDArray[np.float64]:
        """(nq,) the starting posture."""
        return self._stance_qpos.copy()

    # ------------------------------------------------------------------ helpers

    def _points(self, pair: tuple[str, str] | None) -> tuple[NDArray, NDArray, NDArray]:
        """(nfeet, 3) contact points (the spheres' lowest points), the CoM (3,) [m] and its
        velocity (3,) [m/s] (new arrays), with M into ``_mass`` (nv, nv), every foot's J and
        J̇ at its point into ``_jac`` and ``_jac_dot`` (3 nfeet, nv), the trunk's rotational
        ones into ``_trunk_jr`` / ``_trunk_jrd``, the CoM's J into ``_jcom`` and, for a
        swinging pair the swing-leg RHC plans, its hips' and feet's positions into
        ``_pair_pos``, their J into ``_pair_jacs`` and the hips' J̇ into ``_hip_jac_dots``:
        mj_fullM's M and MuJoCo's Jacobians bit for bit, in one compiled call
        (:func:`~zmpwalk._quadruped_kernels.point_frames`) instead of up to 18 binding
        calls. The points' array is the controller's own, refilled every tick."""
        com, com_vel = np.empty(3), np.empty(3)
        point_frames(*self._frame_head, *self._frame_requests[pair], *self._frame_tail, com,
                     com_vel)  # fmt: skip
        return self._contact_points, com, com_vel

    def _in_contact(self) -> NDArray[np.bool_]:
        """(nfeet,) the feet touching a ground geom (:func:`~zmpwalk.walking.feet_in_contact`)."""
        return feet_in_contact(self.robot.model, self._data, self._is_ground,
                               self._foot_of_geom, self._nfeet)  # fmt: skip

    def _support(self, i: int) -> tuple[int, ...]:
        """The feet held in phase i (:func:`~zmpwalk.walking.held_feet` of its plan)."""
        self._held = held = held_feet(self._planned[i], self._held, self._in_contact)
        return held

    def _feet(self, i: int, held: tuple[int, ...]) -> tuple:
        """The tick's feet in phase i with ``held`` held, made once per (i, held) and
        re-used: held (nh,) and free (nfree,) as arrays, descend (nfree,) whether a free foot
        is a planned stance foot still descending, the swing array (nfree, 9) whose rows the
        swinging feet's paths fill every tick (a descending foot's row is not read), the
        swinging feet (nsw,), their rows of it (nsw,) and their footholds (nsw, 2) [m], with
        the swing array (None: no foot swings), and the phase's swinging pair's (front,
        rear) feet and their rows of the swing array (2,) each (−1: not swinging; None: no
        pair)."""
        feet = self._feet_of.get((i, held))
        if feet is None:
            free = tuple(k for k in range(self._nfeet) if k not in held)
            footholds = self._footholds[i]
            descend = np.array([self._name[k] not in footholds for k in free], dtype=np.bool_)
            swing = np.zeros((len(free), 9))  # each path's position, velocity, acceleration
            rows = [f for f in range(len(free)) if not descend[f]]
            swinging = None
            if rows:
                targets = [footholds[self._name[free[f]]] for f in rows]
                swinging = (np.array([free[f] for f in rows], dtype=np.int64),
                            np.array(rows, dtype=np.int64), np.array(targets), swing)  # fmt: skip
            pair = self._pairs[i]
            slots = None
            if pair is not None:
                row_of = {k: f for f, k in enumerate(free) if not descend[f]}
                pair_feet = [self._foot[n] for n in pair]
                pair_rows = [row_of.get(k, -1) for k in pair_feet]
                slots = (np.array(pair_feet, dtype=np.int64), np.array(pair_rows, dtype=np.int64))
            feet = self._feet_of[(i, held)] = (
                np.array(held, dtype=np.int64), np.array(free, dtype=np.int64), descend, swing,
                swinging, slots,
            )  # fmt: skip
        return feet

    def _progress(self, i: int, t: float) -> tuple[float, tuple[float, float, float]]:
        """Phase i's progress s at t (0 at its start, 1 at its end) and its minimum-jerk
        blend (b, db/ds, d²b/ds²), which the swing paths and the heading share."""
        start, dur, _, _ = self._timing[i]
        s = (t - start) / dur
        return s, _blend(s)

    def _swing_targets(self, i: int, s: float, blend: tuple, points: NDArray,
                       swinging: tuple) -> None:  # fmt: skip
        """Each swinging foot's path in phase i at progress s, ``blend`` its blend
        (:meth:`_progress`; minimum-jerk from its lift-off point, where it was at the phase's
        first tick (that tick's ``points``), to its foothold, apex ``swing_height`` ·
        sin²(π s)): position, velocity and acceleration into its row (9,) of the tick's swing
        array (``swinging`` as :meth:`_feet`'s). The phase's blend and apex in floats, once for
        all feet; the rows in one compiled call
        (:func:`~zmpwalk._quadruped_kernels.swing_rows`): every tick, where numpy's per-call
        cost would tell."""
        if swinging is None:
            return
        start, dur, _, _ = self._timing[i]
        b, db, ddb = blend
        sc = min(max(s, 0.0), 1.0)
        w = math.pi / dur
        h = self.gait.swing_height
        v, a = db / dur, ddb / dur**2
        lift = h * math.sin(math.pi * sc) ** 2  # the apex's height, rate and curvature
        lift_rate = h * w * math.sin(2 * math.pi * sc)
        lift_acc = 2 * h * w * w * math.cos(2 * math.pi * sc)
        swing_rows(start, b, v, a, lift, lift_rate, lift_acc, self.ground, *swinging, points,
                   self._lift_offs, self._lift_times)  # fmt: skip

    def _plan_swing(self, t: float, i: int, pair: tuple[str, str], com, yaw: float) -> None:
        """Measure the swinging pair (front, rear: hips and feet, the hips' J̇) and re-plan
        them with the swing-leg RHC in the heading plane of ``yaw``."""
        rhc = self.swing_rhc
        # the hips, then the feet (slot order), with their Jacobians from _points
        rhc.measure_jacobians(yaw, com, self._pair_points, self._pair_point_jacs, self._qvel,
                              self.ground)  # fmt: skip
        start, dur, _, _ = self._timing[i]
        if self._pair_paths[0] != start:  # the pair's lift-off points and footholds
            # the feet's centres along their paths (_swing_targets' positions, after the
            # phase their footholds), as the swing-leg RHC follows them: ending
            # TOUCHDOWN_DEPTH under the ground, by the paths' own blend
            height, up = self.gait.swing_height, rhc.legs[0].sole[1]
            paths = np.array([
                leg_path(self._lift_offs[self._foot[n]], (*self._footholds[i][n], self.ground),
                         start, dur, height, up=up, depth=TOUCHDOWN_DEPTH)
                for n in pair
            ])  # fmt: skip
            self._pair_paths = (start, paths)
        _, paths = self._pair_paths
        # the CoG RHC's own plan (the local extrapolation of its first input, which the biped
        # uses, tipped the trot over a calf at 10 s)
        rhc.update(t, start, paths, self.planner.plan_states(t))

    def _legged_swing(self, slots: tuple, swing: NDArray, points: NDArray) -> None:
        """The swinging pair's feet's tasks with their sagittal part from the swing-leg RHC,
        relative to their hips (:meth:`~zmpwalk.leg_planner.SwingLegRhc.swing_task`; ``_jac``
        and ``_jac_dot`` are changed in place, the swinging feet's rows of ``swing`` (nfree,
        9) replaced by the tasks' targets): ``slots`` the pair's feet and rows (:meth:`_feet`).
        The linear leg's (the trot's) in one compiled call for both
        (:func:`~zmpwalk._quadruped_kernels.pair_swing_tasks`)."""
        rhc = self.swing_rhc
        pair_feet, rows = slots
        if rhc.settings.nonlinear:  # the torque inputs' accelerations: leg by leg
            for slot, (k, r) in enumerate(zip(pair_feet.tolist(), rows.tolist(), strict=True)):
                if r >= 0:
                    jac, jac_dot = self._jac_views[k]
                    target = swing[r].reshape(3, 3)
                    target[:] = rhc.swing_task(slot, jac, jac_dot, self._pair_jacs[0, slot],
                                               self._hip_jac_dots[slot], self._qvel, points[k],
                                               target)  # fmt: skip
            return
        c, s = rhc.heading
        pair_swing_tasks(rhc.x, rhc.u, *self._swing_columns, c, s, pair_feet, rows,
                         *self._swing_rows, swing)  # fmt: skip

    # ------------------------------------------------------------------ update

    def update(self, state: mujoco.MjData, t: float) -> TrackingOutput:
        """Motor commands at time t from the measured qpos and qvel."""
        model, data, g = self.robot.model, self._data, self.gains
        qpos, qvel = self._qpos, self._qvel
        plant, plant_qpos, plant_qvel = self._plant
        if state is not plant:
            self._plant = plant, plant_qpos, plant_qvel = state, state.qpos, state.qvel
        qpos[:] = plant_qpos
        qvel[:] = plant_qvel
        control_kinematics(model, data, self._qfrc_bias)
        lo, hi = self._phase_window
        if lo <= t < hi:
            i = self._phase_index
        else:  # (the gait's phase_index, looked up once a phase)
            i, lo, hi = phase_span(self._phase_starts, t)
            self._phase_index, self._phase_window = i, (lo, hi)
        held = self._support(i)
        points, com, com_vel = self._points(self._pairs[i])  # the tick's M and Jacobians too
        plan = self.planner.update(t, com, com_vel)
        self.last_plan = plan
        acc_des = plan.com_acc  # the plan's own array: the kernel only reads it
        if plan.feedback:
            wc = g.com_omega
            acc_des = acc_des + (wc * wc * (plan.com - com) + 2 * wc * (plan.com_vel - com_vel))

        held_ids, free_ids, descend, swing, swinging, slots = self._feet(i, held)
        fz = self.mass * max(float(acc_des[2]) + self.gravity, 0.05 * self.gravity)
        zmp_ref = np.asarray(plan.zmp, dtype=float)
        s, blend = self._progress(i, t)
        self._swing_targets(i, s, blend, points, swinging)
        _, _, yaw, next_yaw = self._timing[i]  # the trunk's: blended to the next phase's
        heading = yaw + blend[0] * (next_yaw - yaw)
        if self.swing_rhc is not None:
            pair = self._pairs[i]
            if pair is None:
                self.swing_rhc.idle()
            else:
                # (the pair's feet swing, a foothold each: _swing_targets has taken their
                # lift-off points, which the paths start from)
                self._plan_swing(t, i, pair, com, heading)
                if self.swing_rhc.ready:
                    self._legged_swing(slots, swing, points)
        nu, nv = self._nu_nv
        ctrl, saturated, qacc = np.empty(nu), np.empty(nu, dtype=np.bool_), np.empty(nv)
        control_point_feet(
            *self._kernel_head, held_ids, free_ids, descend, swing, zmp_ref, acc_des, fz,
            self._trunk_xmat, heading, *self._kernel_tail, ctrl, saturated, qacc,
        )  # fmt: skip
        # the plan's own arrays (a Plan is a value: never changed)
        ref = PostureReference(qpos=qpos.copy(), qvel=qvel.copy(), qacc=qacc, com=plan.com,
                               zmp=zmp_ref)  # fmt: skip
        return TrackingOutput(ctrl=ctrl, saturated=saturated, reference=ref)


def quadruped_controller(scenario, robot: Robot, stance: NDArray) -> QuadrupedController:
    """The trot or crawl of a scenario: the gait from the feet where they stand, the RHC (or
    the preview baseline) and the controller.

    Raises:
        ScenarioError: The gait does not fit the scenario (too few steps, bad durations).
    """
    from zmpwalk.errors import ScenarioError
    from zmpwalk.gait import plan_crawl, plan_trot
    from zmpwalk.planner import HeightProfile, PreviewPlanner, ZmpTrack
    from zmpwalk.tracking import PostureController

    period = scenario.sim.control_period
    q0 = PostureController(robot, stance, control_period=period).stance_qpos
    data = mujoco.MjData(robot.model)
    data.qpos[:] = q0
    mujoco.mj_forward(robot.model, data)
    feet = {n: robot.foot_pose(data, n).position for n in QUADRUPED_FEET}
    ground = float(np.mean([p[2] for p in feet.values()]))
    centre = np.mean([p[:2] for p in feet.values()], axis=0)
    g = scenario.gait
    half_length, half_width = nominal_stance(robot)
    common = dict(
        n_steps=g.n_steps, step_length=g.step_length, start_delay=g.start_delay,
        half_length=half_length, half_width=half_width,
        lateral_step=g.lateral_step, turn_deg=g.turn, swing_height=g.swing_height,
        start=(float(centre[0]), float(centre[1]), 0.0),
        start_feet={n: p[:2] for n, p in feet.items()},
    )  # fmt: skip
    try:
        if g.kind == "trot":
            gait = plan_trot(step_duration=g.single_support, four_foot=g.double_support,
                             **common)  # fmt: skip
        else:
            gait = plan_crawl(swing_duration=g.single_support, shift_duration=g.double_support,
                              **common)  # fmt: skip
    except ScenarioError as err:
        raise ScenarioError(str(err), path=scenario.source, key="gait.n_steps") from None
    p = scenario.planner
    if p.kind == "rhc" and p.solver != "cgmres":
        raise ScenarioError(
            f'{p.solver!r} is not available in the closed loop yet: use "cgmres"',
            path=scenario.source,
            key="planner.solver",
        )
    com = robot.com_position(data)
    height = float(com[2] - ground)
    profile = HeightProfile(stand=height, walk=height, ramp_end=0.0)
    track = ZmpTrack(gait)
    if p.kind == "rhc":
        planner = LinePlanner(
            track, gait, along=LINE_ALONG, height=profile, dt=period,
            horizon=p.horizon, n_div=p.n_div, zeta=p.zeta, gmres_iterations=p.gmres_iterations,
            ground=ground,
        )  # fmt: skip
    else:
        planner = PreviewPlanner(track, com[:2], height=profile, ground=ground, dt=period)
    planner.warm_up(com, np.zeros(3))
    swing_rhc = None
    if p.kind == "rhc" and p.swing_leg:
        if g.kind != "trot":
            raise ScenarioError(
                "planner.swing_leg plans a trot's swinging diagonal pair: set it false for "
                f"the {g.kind!r} gait",
                path=scenario.source,
                key="planner.swing_leg",
            )
        # the hips' offsets from the keyframe, not the seeded start: they are constants of
        # the generated model (a start of its own would compile a model of its own per seed)
        geometry, offsets = quadruped_leg(robot, robot.stand_qpos())
        # a point foot may go only 1 cm below its centre's height on the ground (the biped's
        # ankle 2 cm: a sole's depth under it; with 2 cm the foot's sphere struck the ground);
        # a 0.3 s swing needs a stiffer leg (R of Θ̈ 0.01, not 0.1: measured 61 % of the
        # touchdowns more than 30 ms early with 0.1). The pair's 60 unknowns took 30 plain
        # GMRES iterations (residual median 0.17, p99 2.8; with 20: 0.58, 13); preconditioned
        # by the stages' blocks 8 do as well (the trot's median 0.199, p99 1.84 against 0.202,
        # 1.91 with 30 plain), a quarter of the time; with 6 the push scenario fell once
        settings = SwingLegSettings(margin=0.01, torque=0.01, gmres_iterations=8,
                                    preconditioner="block-jacobi",
                                    refactor_every=REFACTOR_EVERY)  # fmt: skip
        swing_rhc = SwingLegRhc([geometry, geometry], offsets, dt=period, settings=settings)
        swing_rhc.warm_up()
    return QuadrupedController(robot, q0, gait, planner, control_period=period, ground=ground,
                               swing_rhc=swing_rhc)  # fmt: skip


def nominal_stance(robot: Robot) -> tuple[float, float]:
    """Half the length and half the width [m] of the feet's rectangle in the stance keyframe
    (about its centre, trunk frame = world at the keyframe): where the gait puts the feet
    about the body at every step, so each robot trots on its own stance."""
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = robot.stand_qpos()
    mujoco.mj_kinematics(model, data)
    feet = np.array([robot.foot_pose(data, n).position[:2] for n in QUADRUPED_FEET])  # (4, 2)
    offsets = np.abs(feet - feet.mean(axis=0))
    # to the micrometre: the keyframe's geometry, not the float noise of its kinematics
    return round(float(offsets[:, 0].mean()), 6), round(float(offsets[:, 1].mean()), 6)


def _swinging_pair(phase: TrotPhase) -> tuple[str, str] | None:
    """The phase's swinging diagonal pair, front leg first (None: not a trot's two-foot
    phase)."""
    swing = phase.swing
    if len(swing) != 2:
        return None
    return tuple(sorted(swing, key=lambda n: n[0] != "F"))  # FL/FR before RL/RR


def quadruped_leg(robot: Robot, stance_qpos) -> tuple[LegGeometry, list[tuple[float, float]]]:
    """The quadruped's leg as the seed's 2-link leg (:func:`zmpwalk.walking.lumped_leg`: hip
    flexion axis → knee axis → foot centre, the contact sphere's; knees behind) and the
    (forward, up) offsets of a front and a rear hip from the CoM in the stance [m, kg]."""
    model = robot.model
    description = robot.description
    front, rear = description.groups["left"]  # the legs of one side: a front and a rear one
    leg = description.leg(front)
    lengths, masses, data = lumped_leg(robot, leg, end_geom=contact_geom(model, leg))
    radius = description.leg(front).contact.size[0]
    geometry = LegGeometry(lengths=lengths, masses=masses, sole=(0.0, radius), knee=1.0)
    data.qpos[:] = stance_qpos
    mujoco.mj_forward(model, data)
    com = data.subtree_com[robot.index.base_body]
    offsets = []
    for name in (front, rear):
        a = data.xanchor[model.joint(description.leg(name).hip_pitch).id] - com
        offsets.append((float(a[0]), float(a[2])))
    return geometry, offsets


EARLY_TOUCHDOWN = 0.03  # [s] a swing foot landing earlier than this before its schedule rolls
DIAGONAL_TOLERANCE = 0.01  # [m] the reference ZMP this close to the measured diagonal counts


def gait_metrics(ts, gait: TrotGait, period: float) -> dict[str, float]:
    """The quadruped's criterion values from a run's arrays and its gait plan.

    - ``min_on_time_touchdown_fraction``: of the planned swings that ended within the run, the
      fraction whose foot first touched the ground (raw contact, 2 % of the weight) after
      lifting off no earlier than ``EARLY_TOUCHDOWN`` before the scheduled touchdown (an early
      one is the body rolling over the diagonal onto a swing foot);
    - over diagonal support (exactly two diagonal feet in contact: the contacts debounced over
      40 ms, each change dated where it began; ticks within 20 ms of a change excluded):
      ``min_diagonal_ref_on_segment_fraction``, the fraction of ticks whose reference ZMP is
      within ``DIAGONAL_TOLERANCE`` of the segment between the two measured contact points,
      and ``max_diagonal_zmp_tracking_rms`` [m], RMS(measured − reference ZMP);
    - over three-foot support (same exclusions): ``min_3foot_zmp_margin_p1`` [m], the 1st
      percentile of the measured ZMP's margin in the support triangle.
    """
    from zmpwalk import metrics
    from zmpwalk.geometry import point_segment_distance

    t = np.asarray(ts["t"], dtype=float)
    out: dict[str, float] = {}
    raw = np.asarray(ts["foot_contact"], dtype=bool)
    if len(t) < 2:
        return out
    # planned swings: (foot, lift-off, touchdown)
    on_time, swings = 0, 0
    for before, phase in zip(gait.phases[:-1], gait.phases[1:], strict=True):
        for name in set(phase.swing) - set(before.swing):
            end = next((p.start for p in gait.phases if p.start > phase.start
                        and name in p.stance), None)  # fmt: skip
            if end is None or end > t[-1]:
                continue
            k = QUADRUPED_FEET.index(name)
            lift, land = round(phase.start / period), round(end / period)
            air = np.flatnonzero(~raw[lift : land + 1, k])
            if air.size == 0:
                continue  # never left the ground: not a swing (the touchdown count says so)
            first_air = lift + int(air[0])
            touch = np.flatnonzero(raw[first_air:, k])
            swings += 1
            if touch.size == 0 or (first_air + touch[0]) * period >= end - EARLY_TOUCHDOWN:
                on_time += 1
    out["min_on_time_touchdown_fraction"] = on_time / swings if swings else math.nan
    n = max(1, round(metrics.TOUCHDOWN_DEBOUNCE / period))
    # debounced over 40 ms, each change dated where it began (the causal debounce flips n
    # ticks late, which would leave the real contact changes outside the exclusion window)
    late = metrics.debounce(raw, n)
    # (a run shorter than n ticks: its last row throughout, as many rows as the run)
    phases = np.concatenate([late[n:], np.repeat(late[-1:], min(n, len(late)), axis=0)])
    change = np.flatnonzero(np.any(phases[1:] != phases[:-1], axis=1)) + 1
    near = np.zeros(len(phases), dtype=bool)
    w = round(metrics.CONTACT_CHANGE_EXCLUSION / period)
    for i in change:
        near[max(0, i - w) : i + w + 1] = True
    count = phases.sum(axis=1)
    diagonal = (count == 2) & ~near & (phases[:, 0] == phases[:, 3])  # FL with RR, FR with RL
    feet = np.asarray(ts["foot_position"])[:, :, :2]
    ref = np.asarray(ts["zmp_ref"], dtype=float)
    zmp = np.asarray(ts["zmp_measured"], dtype=float)
    rows = np.flatnonzero(diagonal & np.isfinite(zmp).all(axis=1))
    if rows.size:
        on = [
            point_segment_distance(ref[k], *feet[k][phases[k]]) <= DIAGONAL_TOLERANCE for k in rows
        ]
        out["min_diagonal_ref_on_segment_fraction"] = float(np.mean(on))
        err = np.linalg.norm(zmp[rows] - ref[rows], axis=1)
        out["max_diagonal_zmp_tracking_rms"] = float(np.sqrt(np.mean(err**2)))
    else:
        out["min_diagonal_ref_on_segment_fraction"] = math.nan
        out["max_diagonal_zmp_tracking_rms"] = math.nan
    margin = np.asarray(ts["zmp_margin"], dtype=float)
    three = (count == 3) & ~near & np.isfinite(margin)
    out["min_3foot_zmp_margin_p1"] = (
        float(np.percentile(margin[three], 1)) if three.any() else math.nan
    )
    return out
