"""Time-optimal time law along a path, under Cartesian acceleration (incl. centripetal), jerk,
joint speed, joint acceleration and motor torque limits.

Method (own forward/backward integration; why not ``toppra`` is below):

1. Phase plane on a grid in s: at each node the admissible s̈ interval for path speed v comes from
   - Cartesian: ‖p' s̈ + p'' v²‖ ≤ a_max (quadratic in s̈; p'' v² is the centripetal part),
   - joints: |q'_i| v ≤ q̇_max and |q'_i s̈ + q''_i v²| ≤ q̈_max,
   - torques: |A_i s̈ + B_i v² + F_i v + C_i| ≤ τ_max from the dynamic model with the payload
     (C: gravity and dry friction f_s sign(q'_i); F = f_v q'_i).
   A backward pass (maximal deceleration from the end) and a forward pass (maximal acceleration,
   capped by the backward profile and the velocity limit curve) give the acceleration-limited
   time-optimal profile (TOPP by numerical integration).
2. Jerk: the profile's s(t) is passed through a moving average of width T_j = 2 a_max / j_max.
   Averaging keeps |s̈| within the bounds it had and makes |s⃛| ≤ (max s̈ − min s̈)/T_j ≤ j_max;
   the motion lasts exactly T_j longer. Because the averaged speed at a point mixes speeds of
   nearby points, the limits are re-checked on the result; where one is exceeded the speed cap is
   lowered locally (over the distance the filter mixes) and the passes are run again, until every
   constraint holds at every break of the result. The acceleration used is
   min(a_max, (j_max √S / 2)^(2/3)), which minimises the filter's added time for short moves.

Why not toppra: TOPP-RA handles first- and second-order constraints but no jerk bound, and takes
the centripetal part of ‖a‖ ≤ a_max only through a linearisation; both are exact here, and the
passes are cheap enough to plan a full cycle in a few milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import minimum_filter1d

from par4_driver.errors import PlanningError
from par4_driver.model.config import Payload, RobotConfig
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.kinematics import Kinematics
from par4_driver.model.limits import JointLimitSet
from par4_driver.model.robot import DynamicModel, RobotModel, robot_dynamics, robot_kinematics
from par4_planner.motion.paths import CompositePath
from par4_planner.motion.timelaws import CubicLaw, TimeLaw, adaptive_law_on_path
from par4_planner.motion.trajectory import resolve_joints

__all__ = [
    "PathConstraints",
    "ToppLimits",
    "cartesian_jerk_peak",
    "time_optimal_law",
    "time_scaled",
    "torque_minimal_law",
]

F64 = NDArray[np.float64]

# Relative excess over a limit that the law's own check accepts (rounding at an active bound:
# a straight segment at exactly a_max evaluates to a_max (1 + 1e-8)).
LIMIT_TOLERANCE = 1e-6

# Relative rounding of the Cartesian discriminant in ``accel_bounds`` (of α a_max²) still
# taken as zero: it admits accelerations at most ~1e-9 relative above a_max.
D_ROUNDING = 1e-9

# ``PathConstraints.ratios(screen=True)``: the torque and joint-acceleration uses interpolated
# from the node rows are trusted below 1 − SCREEN_MARGIN (torque rows: less the dry friction's
# jump 2 f_s / τ_lim as well, ``screen_margins``), the exact model is used above, on grids up to
# SCREEN_MAX_STEP [m]. Apart from the friction jump the interpolation misses by < 0.03 of the
# limit on conveyor moves at 2 and 4 mm, a seventh of this margin
# (test_topp_screen_decides_as_the_exact_check measures it); coarser grids use the model only.
SCREEN_MARGIN = 0.2
SCREEN_MAX_STEP = 4e-3


@dataclass(frozen=True, slots=True)
class ToppLimits:
    """Bounds of the time-optimal law: the path's Cartesian bounds, and the joint limits.

    Attributes:
        a_max: Cartesian acceleration bound incl. centripetal [m/s²].
        j_max: bound on the *path* jerk |s⃛| [m/s³]. The tool's Cartesian jerk adds the
            curvature terms 3 p'' ṡ s̈ + p''' ṡ³ and exceeds it at low values (7.4× at 5e3 on the
            Adept cycle, within it from 5e4 up): use ``cartesian_jerk`` to bound that.
        torque: motor torque bound [N·m] (None: the joint limits' torque); it overrides
            ``joints.torque`` (the bound a torque-minimal search lowers).
        cartesian_jerk: bound on the tool's Cartesian jerk ‖x⃛‖ [m/s³] (None: not bounded).
        joints: the joint limits whose velocity, acceleration and torque hold along the path
            (None: the robot's, ``JointLimitSet.from_config``: the type the driver validates
            goals with).
    """

    a_max: float = 150.0
    j_max: float = 1e5
    torque: float | None = None
    cartesian_jerk: float | None = None
    joints: JointLimitSet | None = None

    def joint_limits(self, config: RobotConfig) -> JointLimitSet:
        """The joint limits the law holds to on ``config``'s robot (``torque`` applied)."""
        base = self.joints if self.joints is not None else JointLimitSet.from_config(config)
        # a torque bound lowers the drives' (a higher one cannot raise what they deliver)
        return base if self.torque is None else replace(base, torque=min(self.torque, base.torque))


@dataclass(frozen=True)
class PathConstraints:
    """Per-node coefficients of every constraint along the path (arrays over n nodes)."""

    s: F64
    cart_alpha: F64  # |p'|²
    cart_beta: F64  # p'·p''
    cart_gamma: F64  # |p''|²
    rows_A: F64  # (n, m) linear rows |A a + B v² + F v + C| <= lim
    rows_B: F64
    rows_F: F64
    rows_C: F64
    rows_lim: F64  # (n, m): each row's limit at each node (lowered locally when needed)
    v_cap: F64  # joint-speed and Cartesian velocity limit curve
    a_max: float
    j_max: float
    q_speed_per_v: F64  # max_i |q'_i| / q̇_max: joint-speed use per unit path speed
    # the model behind the rows, for exact checks between nodes (``ratios``)
    dyn: DynamicModel | None = None
    payload: Payload | None = None

    @classmethod
    def build(
        cls,
        path: CompositePath,
        config: RobotConfig,
        limits: ToppLimits,
        s: F64,
        kin: RobotModel,
        dyn: DynamicModel,
        payload: Payload | None = None,
    ) -> PathConstraints:
        e = path.evaluate(s)
        X, X1, X2 = (
            _pose_rows(p, th) for p, th in ((e.p, e.theta), (e.dp, e.dtheta), (e.ddp, e.ddtheta))
        )
        p = config.dynamics
        zero = np.zeros_like(X)
        n = s.size
        if type(kin) is Kinematics and type(dyn) is Dynamics:
            # the Par4's own models: IGM and joint motion in one pass, and the three torque
            # sets below with one J_x solve (3 right-hand sides); the same values up to rounding
            try:
                q, q1, q2, Jx, jq = kin.resolve_motion(X, X1, X2)  # q', q'' (ṡ = 1, s̈ = 0)
            except Exception as err:
                raise PlanningError(f"time-optimal law: path leaves the workspace: {err}") from err
            sign = np.sign(q1)
            t3 = dyn.torques_at_poses(
                X,
                q,
                np.stack([zero, zero, X1]),
                np.stack([zero, X1, X2]),
                np.stack([zero, zero, q1]),
                np.stack([zero, q1, q2]),
                payload=payload,
                jacobians=(Jx, jq),
            ).reshape(3 * n, 4)
        else:
            try:
                q = kin.joints_from_pose(X)
            except Exception as err:
                raise PlanningError(f"time-optimal law: path leaves the workspace: {err}") from err
            q1, q2, Jx, jq = kin.joint_motion(X, q, X1, X2)  # q' and q'' (ṡ = 1, s̈ = 0)
            sign = np.sign(q1)
            # the torques at rest, at s̈ = 1 and at ṡ = 1 in one call (one model evaluation's
            # overhead instead of three; the Jacobians depend on the pose only)
            t3 = dyn.torques(
                np.concatenate([X, X, X]),
                np.concatenate([zero, zero, X1]),
                np.concatenate([zero, X1, X2]),
                np.concatenate([q, q, q]),
                np.concatenate([zero, zero, q1]),
                np.concatenate([zero, q1, q2]),
                payload=payload,
                jacobians=(np.concatenate([Jx, Jx, Jx]), np.concatenate([jq, jq, jq])),
            )
        C = t3[:n] + p.f_s * sign
        A = t3[n : 2 * n] - C + p.f_s * sign
        B = t3[2 * n :] - C - p.f_v * q1
        jl = limits.joint_limits(config)
        tau, qdd, qd = jl.torque, jl.acceleration, jl.velocity
        rows_A = np.hstack([A, q1])
        rows_B = np.hstack([B, q2])
        rows_F = np.hstack([p.f_v * q1, np.zeros_like(q1)])
        rows_C = np.hstack([C, np.zeros_like(q1)])
        lim = np.tile(np.array([tau] * 4 + [qdd] * 4), (s.size, 1))
        with np.errstate(divide="ignore"):
            v_joint = np.min(qd / np.abs(q1), axis=1)
        alpha = np.einsum("nc,nc->n", e.dp, e.dp)
        beta = np.einsum("nc,nc->n", e.dp, e.ddp)
        gamma = np.einsum("nc,nc->n", e.ddp, e.ddp)
        # ‖a‖² ≥ (γ − β²/α) v⁴ whatever s̈: the pure centripetal cap
        g_eff = np.maximum(gamma - beta * beta / alpha, 0.0)
        with np.errstate(divide="ignore"):
            v_cart = np.where(g_eff > 0, (limits.a_max**2 / g_eff) ** 0.25, np.inf)
        # From rest to rest, v² ≤ a_max S anywhere on the path: no need to look higher.
        v_cap = np.minimum(np.minimum(v_joint, v_cart), math.sqrt(limits.a_max * s[-1]))
        out = cls(
            s,
            alpha,
            beta,
            gamma,
            rows_A,
            rows_B,
            rows_F,
            rows_C,
            lim,
            v_cap,
            limits.a_max,
            limits.j_max,
            np.max(np.abs(q1), axis=1) / qd,
            dyn,
            payload,
        )
        return out.with_torque_cap()

    def accel_bounds(self, v: F64) -> tuple[F64, F64]:
        """Feasible s̈ interval [lo, hi] at every node for path speeds v (n,) (vectorised)."""
        v2 = v * v
        D = (self.cart_beta * v2) ** 2 - self.cart_alpha * (
            self.cart_gamma * v2 * v2 - self.a_max**2
        )
        sq = np.sqrt(np.maximum(D, 0.0))
        mbv = -self.cart_beta * v2  # −β v², shared by both roots
        lo = (mbv - sq) / self.cart_alpha
        hi = (mbv + sq) / self.cart_alpha
        # At the centripetal cap itself (v_cap from ``build``) D is 0 up to rounding, often
        # -1e-12: one s̈ is admissible there, not none. Counting it infeasible sent every
        # corner node of every move through ``with_torque_cap``'s search (0.9 ms a call).
        rounding = D_ROUNDING * self.cart_alpha * self.a_max**2
        lo = np.where(D + rounding < 0, np.inf, lo)
        rest = self.rows_B * v2[:, None] + self.rows_F * v[:, None] + self.rows_C
        A = self.rows_A
        with np.errstate(divide="ignore", invalid="ignore"):
            up = (self.rows_lim - rest) / A
            dn = (-self.rows_lim - rest) / A
        # A row's bounds are up and dn, the larger one above (lim ≥ 0, so lim − rest ≥
        # −lim − rest, and dividing by A < 0 swaps them): max and min pick the value the
        # sign test would. Rows with |A| ≤ 1e-12 ("flat") bound nothing but may be infeasible
        # outright; they are rare (q'_i = 0 at a node), so handled only when present
        # (~20 µs less per call on the ~1200 row values of a move).
        hi_r = np.maximum(up, dn)
        lo_r = np.minimum(up, dn)
        flat = np.abs(A) <= 1e-12  # not (A > 1e-12 or A < −1e-12)
        any_flat = bool(flat.any())
        if any_flat:
            hi_r = np.where(flat, np.inf, hi_r)
            lo_r = np.where(flat, -np.inf, lo_r)
            bad = np.any(flat & (np.abs(rest) > self.rows_lim), axis=1)
        hi = np.minimum(hi, hi_r.min(axis=1))
        lo = np.maximum(lo, lo_r.max(axis=1))
        if any_flat:
            lo = np.where(bad, np.inf, lo)
        return lo, hi

    def reversed(self) -> PathConstraints:
        """The constraints seen along the path run backwards (s' = S − s).

        p' and s̈ change sign, p'' and v² do not: β and the rows' A flip sign. A backward
        (maximal-deceleration) pass is then a forward pass over the reversed constraints.
        """
        S = self.s[-1]
        r = slice(None, None, -1)
        return PathConstraints(
            S - self.s[r],
            self.cart_alpha[r],
            -self.cart_beta[r],
            self.cart_gamma[r],
            -self.rows_A[r],
            self.rows_B[r],
            self.rows_F[r],
            self.rows_C[r],
            self.rows_lim[r],
            self.v_cap[r],
            self.a_max,
            self.j_max,
            self.q_speed_per_v[r],
            self.dyn,
            self.payload,
        )

    def max_accel_pass(self, cap: F64) -> F64:
        """Integrate v_{k+1}² = v_k² + 2 h s̈_max from rest, capped by ``cap``; return v (n,).

        s̈_max is taken at both ends of each interval (predictor-corrector) so the bound holds
        over the whole step. Pure-float loop: it is sequential by nature.
        """
        al, be, ga = self.cart_alpha.tolist(), self.cart_beta.tolist(), self.cart_gamma.tolist()
        h2 = (2.0 * np.diff(self.s)).tolist()
        capl = cap.tolist()
        amax2 = self.a_max**2
        # Only rows that can bind somewhere (|A| a_max + |B| v² + |F| v + |C| > lim) are
        # evaluated; from rest to rest, v² ≤ a_max S bounds the speed anywhere on the path.
        # On a pick-and-place cycle that is usually none of them.
        v_reach = math.sqrt(self.a_max * (self.s[-1] - self.s[0]))
        vc = np.minimum(self.v_cap, v_reach)[:, None]
        reach = (
            np.abs(self.rows_A) * self.a_max
            + np.abs(self.rows_B) * vc**2
            + np.abs(self.rows_F) * vc
            + np.abs(self.rows_C)
        )
        live = reach > self.rows_lim
        rows: dict[int, list[tuple[float, float, float, float, float]]] = {
            int(k): [
                (
                    float(self.rows_A[k, r]),
                    float(self.rows_B[k, r]),
                    float(self.rows_F[k, r]),
                    float(self.rows_C[k, r]),
                    float(self.rows_lim[k, r]),
                )
                for r in np.flatnonzero(live[k])
            ]
            for k in np.flatnonzero(live.any(axis=1))
        }

        def hi(k: int, v: float) -> float:
            v2 = v * v
            bv = be[k] * v2
            D = bv * bv - al[k] * (ga[k] * v2 * v2 - amax2)
            out = (-bv + math.sqrt(D)) / al[k] if D > 0.0 else -bv / al[k]
            for A, B, F, C, lim in rows.get(k, ()):
                rest = B * v2 + F * v + C
                if A > 1e-12:
                    out = min(out, (lim - rest) / A)
                elif A < -1e-12:
                    out = min(out, (-lim - rest) / A)
            return out

        n = len(capl)
        # On straight lines (p'' = 0) with no live row the bound does not depend on v: hi's
        # value, computed once with the same operations (most of a cycle's nodes; a call each
        # was most of the pass's time)
        # (evaluated for all nodes at once: numpy's float64 operations and sqrt round as
        # Python's, so each value is the one the scalar formula gives; ~30 µs less a pass)
        line = (self.cart_beta == 0.0) & (self.cart_gamma == 0.0)
        line[list(rows)] = False
        alpha = self.cart_alpha
        a_line = np.where(line, (0.0 + np.sqrt(0.0 - alpha * (0.0 - amax2))) / alpha, np.nan)
        fixed = [None if a != a else a for a in a_line.tolist()]  # NaN: not a line node
        v = [0.0] * n
        vk = 0.0
        for k in range(n - 1):
            a = fixed[k]
            if a is None:
                a = hi(k, vk)
            vn2 = vk * vk + h2[k] * a
            # the predicted speed, never above the cap (beyond it the limits may have no
            # admissible s̈ at all, and their "bound" would stop the motion)
            a_far = fixed[k + 1]
            if a_far is None:
                a_far = hi(k + 1, min(math.sqrt(vn2), capl[k + 1]) if vn2 > 0.0 else 0.0)
            if a_far < a:
                vn2 = vk * vk + h2[k] * a_far
            vk = math.sqrt(vn2) if vn2 > 0.0 else 0.0
            if vk > capl[k + 1]:
                vk = capl[k + 1]
            v[k + 1] = vk
        return np.array(v)

    def derated(self, factor: float) -> PathConstraints:
        """The same constraints with every limit scaled by ``factor`` ≤ 1."""
        if factor >= 1.0:
            return self
        out = replace(
            self,
            rows_lim=self.rows_lim * factor,
            v_cap=self.v_cap * factor,
            a_max=self.a_max * factor,
            j_max=self.j_max * factor,
        )
        return out.with_torque_cap()

    def ratios(
        self,
        s: F64,
        v: F64,
        a: F64,
        j: F64,
        path: CompositePath,
        *,
        kinematic_first: bool = False,
        screen: bool = False,
    ) -> dict[str, F64]:
        """Each constraint's use at samples (s, v, a, j) as a fraction of its limit (1 = at it).

        The Cartesian acceleration uses the exact path derivatives at s (curvature peaks fall
        between grid nodes); torques and joint accelerations come from the same IGM, joint
        motion and dynamic model as the resolved trajectory (interpolated from the node rows
        when the constraints carry no model); the joint-speed use is interpolated.

        ``kinematic_first``: when the Cartesian acceleration, joint speed or path jerk already
        exceeds its limit, the torque and joint-acceleration uses are not computed (returned
        as NaN): the profile is refused anyway, and the dynamic model is most of the cost.

        ``screen``: the torque and joint-acceleration uses are first interpolated from the
        node rows, and computed with the model only at the samples where that estimate is
        above 1 − ``screen_margins``; elsewhere the estimate stands. Exact wherever a limit
        can be reached; the others are within the rows' interpolation error of the exact value,
        so whether the profile holds is decided as without it (the same law, bit for bit:
        ``test_topp_screen_decides_as_the_exact_check``). Used only on grids up to
        ``SCREEN_MAX_STEP``.
        """

        # linear interpolation between the nodes (as np.interp, all columns at once; the clips
        # as two ufunc calls each, np.clip's wrappers cost ~5 µs a call)
        k0 = np.minimum(
            np.maximum(np.searchsorted(self.s, s, side="right") - 1, 0), self.s.size - 2
        )
        table, slope = self._node_table()
        w = np.minimum(np.maximum((s - table[k0, 0]) / slope[k0, 0], 0.0), 1.0)

        def interp(arr: F64) -> F64:
            ww = w if arr.ndim == 1 else w[:, None]
            return arr[k0] + ww * (arr[k0 + 1] - arr[k0])

        e = path.evaluate(s)
        v2 = v * v
        acc = e.dp * a[:, None] + e.ddp * v2[:, None]
        kinematic = {
            "cartesian acceleration": np.linalg.norm(acc, axis=1) / self.a_max,
            "joint speed": v * interp(self.q_speed_per_v),
            "path jerk": np.abs(j) / self.j_max,
        }
        if kinematic_first and max(float(r.max()) for r in kinematic.values()) > (
            1.0 + LIMIT_TOLERANCE
        ):
            nan = np.full(s.shape, np.nan)
            return {**kinematic, "torque": nan, "joint acceleration": nan}
        # every row's limit and coefficients at once: the table's columns 1:, as ``interp``
        # would give them one by one (the same operations on the same values; 3 numpy calls
        # instead of 35, ~100 µs a check)
        m = self.rows_A.shape[1]
        rows_at = table[k0, 1:] + w[:, None] * slope[k0, 1:]
        lim = rows_at[:, :m]
        exact = np.ones(s.shape, dtype=bool)
        if self.dyn is None or (screen and self.s[1] - self.s[0] <= SCREEN_MAX_STEP * 1.0001):
            iA, iB, iF, iC = (rows_at[:, m * k : m * (k + 1)] for k in range(1, 5))
            rows = iA * a[:, None] + iB * v2[:, None]
            rows += iF * v[:, None] + iC
            rows = np.abs(rows) / lim
            if self.dyn is None:
                exact[:] = False
            else:
                exact = np.any(rows > 1.0 - self.screen_margins(lim), axis=1)
        if self.dyn is not None and np.any(exact):
            # exact: the same IGM, joint motion and dynamic model as the resolved trajectory
            k = np.flatnonzero(exact)
            X = _pose_rows(e.p[k], e.theta[k])
            X1 = _pose_rows(e.dp[k], e.dtheta[k])
            Xd = X1 * v[k, None]
            Xdd = X1 * a[k, None] + _pose_rows(e.ddp[k], e.ddtheta[k]) * v2[k, None]
            _, _, qdd, tau = resolve_joints(self.dyn, X, Xd, Xdd, payload=self.payload)
            if np.all(exact):
                rows = np.abs(np.hstack([tau, qdd])) / lim
            else:
                rows[k] = np.abs(np.hstack([tau, qdd])) / lim[k]
        return {
            "cartesian acceleration": kinematic["cartesian acceleration"],
            "torque": rows[:, :4].max(axis=1),
            "joint acceleration": rows[:, 4:].max(axis=1),
            "joint speed": kinematic["joint speed"],
            "path jerk": kinematic["path jerk"],
        }

    def _node_table(self) -> tuple[F64, F64]:
        """(T, D) for the interpolation in ``ratios``: T = [s | rows_lim | rows_A | rows_B |
        rows_F | rows_C] side by side, (n, 1 + 5 m), and its differences between neighbouring
        nodes D = T[1:] − T[:-1] (the arr[k + 1] − arr[k] of linear interpolation). Built once
        per constraints (cached: the arrays are never changed in place)."""
        cached = self.__dict__.get("_table")
        if cached is None:
            table = np.column_stack(
                [self.s, self.rows_lim, self.rows_A, self.rows_B, self.rows_F, self.rows_C]
            )
            cached = (table, table[1:] - table[:-1])
            object.__setattr__(self, "_table", cached)
        return cached

    def screen_margins(self, lim: F64) -> F64:
        """Per row, how far below its limit an interpolated use is trusted (``ratios``):
        ``SCREEN_MARGIN``, plus on torque rows the dry friction's jump 2 f_s / τ_lim (its sign
        flips between two nodes where q' changes sign; the interpolation then misses by up to
        the whole jump)."""
        f_s = self.dyn.params.f_s if self.dyn is not None else 0.0
        out = np.full(lim.shape, SCREEN_MARGIN)
        out[:, :4] += 2.0 * f_s / lim[:, :4]
        return out

    def use_profile(self, law: TimeLaw, path: CompositePath) -> tuple[F64, F64]:
        """(s, largest constraint use) at every break and mid-piece of ``law``."""
        s, ratios = self.use_by_constraint(law, path)
        return s, np.max(np.stack(list(ratios.values())), axis=0)

    def use_by_constraint(
        self,
        law: TimeLaw,
        path: CompositePath,
        *,
        kinematic_first: bool = False,
        screen: bool = False,
    ) -> tuple[F64, dict[str, F64]]:
        """(s, each constraint's use as in ``ratios``) at every break and mid-piece of ``law``.

        Laws without breaks (``t``) are checked every 0.2 ms (at least 600 times).
        """
        if isinstance(law, CubicLaw):
            # breaks and mid-pieces interleaved: increasing, so the path is evaluated segment
            # by segment (``CompositePath.evaluate``'s sorted case)
            t = np.empty(2 * law.t.size - 1)
            t[0::2] = law.t
            t[1::2] = 0.5 * (law.t[1:] + law.t[:-1])
            t -= law.t[0]
        else:
            t = np.linspace(0.0, law.duration, max(601, math.ceil(law.duration / 2e-4) + 1))
        s, v, a, j = law.evaluate(t)
        return s, self.ratios(s, v, a, j, path, kinematic_first=kinematic_first, screen=screen)

    def with_torque_cap(self) -> PathConstraints:
        """Lower ``v_cap`` to the largest speed with a non-empty s̈ interval (bisection)."""
        hi_v = np.minimum(self.v_cap, 100.0)
        lo0, hi0 = self.accel_bounds(hi_v)
        ok = lo0 <= hi0 + 1e-9 * self.a_max
        if ok.all():
            return self
        lo_v = np.zeros_like(self.v_cap)
        l0, h0 = self.accel_bounds(lo_v)
        if np.any(l0 > h0):
            k = int(np.argmax(l0 > h0))
            raise PlanningError(
                f"time-optimal law: infeasible at rest at s = {self.s[k]:.4f} m (gravity "
                "torque beyond the limit?)"
            )
        # Only the nodes whose interval is empty at v_cap are searched (a few, at corners):
        # each round evaluates K speeds per node in one vectorised call and keeps the bracket
        # below the first infeasible one. v_cap ≤ √(a_max S) (a few m/s): after 3 rounds of
        # K = 128 the bracket is 2⁻²¹ of it, well below 1e-5 m/s (as 22 bisection steps, in 3
        # numpy calls instead of 22).
        bad = np.flatnonzero(~ok)
        K = 128
        sub = self.at_nodes(np.repeat(bad, K))
        lo_b, hi_b = lo_v[bad], hi_v[bad]
        frac = np.arange(1, K + 1) / K  # the bracket's upper end is known infeasible
        for _ in range(3):
            grid = lo_b[:, None] + (hi_b - lo_b)[:, None] * frac[None, :]
            l, h = sub.accel_bounds(grid.ravel())
            feas = (l <= h).reshape(bad.size, K)
            first_bad = np.where(feas.all(axis=1), K - 1, np.argmin(feas, axis=1))
            rows = np.arange(bad.size)
            hi_b = grid[rows, first_bad]
            lo_b = np.where(first_bad > 0, grid[rows, np.maximum(first_bad - 1, 0)], lo_b)
        v_cap = self.v_cap.copy()
        v_cap[bad] = lo_b
        return replace(self, v_cap=v_cap)

    def at_nodes(self, idx: np.ndarray) -> PathConstraints:
        """The constraints at the nodes ``idx`` only (for vectorised per-node work)."""
        return replace(
            self,
            s=self.s[idx],
            cart_alpha=self.cart_alpha[idx],
            cart_beta=self.cart_beta[idx],
            cart_gamma=self.cart_gamma[idx],
            rows_A=self.rows_A[idx],
            rows_B=self.rows_B[idx],
            rows_F=self.rows_F[idx],
            rows_C=self.rows_C[idx],
            rows_lim=self.rows_lim[idx],
            v_cap=self.v_cap[idx],
            q_speed_per_v=self.q_speed_per_v[idx],
        )


def _pose_rows(p: F64, theta: F64) -> F64:
    """(n, 4) rows (x, y, z, θ) from p (n, 3) and θ (n,): np.column_stack's values without its
    per-call wrappers (~5 µs each, three per model evaluation)."""
    out = np.empty((p.shape[0], 4))
    out[:, :3] = p
    out[:, 3] = theta
    return out


def _box_filtered(tk: F64, s: F64, v: F64, acc: F64, width: float) -> CubicLaw:
    """Exact moving average of width T of the piecewise-constant-acceleration profile.

    With s_f(t) = (1/T) ∫_{t−T}^{t} s: v_f = (s(t) − s(t−T))/T, a_f = (v(t) − v(t−T))/T and
    s⃛_f = (a(t) − a(t−T))/T, so |s⃛_f| ≤ (max a − min a)/T. s_f is cubic between the breaks t_k
    and t_k + T, so a piecewise-cubic law with those breaks represents it exactly.
    """
    n = tk.size
    dtk = np.diff(tk)
    # ∫ s dt on each interval (s quadratic in t): s_k h + v_k h²/2 + a h³/6
    cum = np.concatenate([[0.0], np.cumsum(s[:-1] * dtk + v[:-1] * dtk**2 / 2 + acc * dtk**3 / 6)])
    t_end, S = tk[-1], s[-1]
    last = n - 2  # the last piece

    def piece(t: F64) -> NDArray[np.intp]:
        """Index of the piece holding each time t (clipped to the first and last piece; as
        np.clip, in two ufunc calls instead of np.clip's ~5 µs of wrappers)."""
        return np.minimum(np.maximum(np.searchsorted(tk, t, side="right") - 1, 0), last)

    def state(t: F64) -> tuple[F64, F64, F64]:
        """Unfiltered s, v and ∫s at times t (rest before 0 and after the end)."""
        tc = np.minimum(np.maximum(t, 0.0), t_end)  # np.clip(t, 0, t_end)
        k = piece(tc)
        h = tc - tk[k]
        a, sk, vk = acc[k], s[k], v[k]
        sv = sk + vk * h + a * h * h / 2
        vv = vk + a * h
        integ = cum[k] + sk * h + vk * h * h / 2 + a * h**3 / 6
        after = np.maximum(t - t_end, 0.0)
        integ = integ + S * after
        before = t < 0
        return (
            np.where(before, 0.0, sv),
            np.where(before | (t > t_end), 0.0, vv),
            np.where(before, 0.0, integ),
        )

    if width <= 1e-9:  # a filter shorter than 1 ns changes nothing but adds rounding
        return CubicLaw(tk, s, v, np.concatenate([acc, [0.0]]), np.zeros(n - 1))
    raw = np.sort(np.concatenate([tk, tk + width]))
    knots = raw[np.concatenate([[True], np.diff(raw) > 1e-12])]
    m = knots.size
    # the state at t and at t − T in one evaluation of each (elementwise: the same values as
    # two calls, for half the ~20 numpy calls' overhead, ~60 µs a law)
    st, vt, it = state(np.concatenate([knots, knots - width]))
    s1, v1, i1 = st[:m], vt[:m], it[:m]
    s0, v0, i0 = st[m:], vt[m:], it[m:]
    mid = 0.5 * (knots[1:] + knots[:-1])
    tm = np.concatenate([mid, mid - width])
    am = np.where((tm < 0) | (tm > t_end), 0.0, acc[piece(tm)])  # a(t) and a(t − T)
    jerk = (am[: m - 1] - am[m - 1 :]) / width
    return CubicLaw(knots, (i1 - i0) / width, (s1 - s0) / width, (v1 - v0) / width, jerk)


def time_optimal_law(
    path: CompositePath,
    config: RobotConfig,
    limits: ToppLimits = ToppLimits(),
    *,
    kin: RobotModel | None = None,
    dyn: DynamicModel | None = None,
    payload: Payload | None = None,
    ds: float = 2e-3,
    max_rounds: int = 12,
    accel_fraction: float | None = None,
) -> CubicLaw:
    """Time-optimal s(t) on ``path`` from rest to rest under ``limits`` (see module docstring).

    Args:
        ds: grid step in s [m].
        max_rounds: rounds of local speed-cap lowering before giving up.
        accel_fraction: use this fraction of a_max (and of the other limits) instead of
            searching for the fastest one.

    Raises:
        PlanningError: the path leaves the workspace, or no profile satisfies the limits.
    """
    kin = kin or robot_kinematics(config)
    dyn = dyn or robot_dynamics(config, kin)
    if limits.cartesian_jerk is not None:
        return _cartesian_jerk_bounded(
            path, config, limits, kin, dyn, payload, ds, max_rounds, accel_fraction
        )
    S = path.length
    if S <= 1e-9:
        raise PlanningError("time-optimal law: zero-length path (nothing to move)")
    n = max(math.ceil(S / ds), 40) + 1
    s = np.linspace(0.0, S, n)
    pc0 = PathConstraints.build(path, config, limits, s, kin, dyn, payload)
    # The box filter adds its width T_j = 2 a/j_max to the motion. With a bang-bang profile of
    # duration ≈ 2√(S/a), the total 2√(S/a) + 2a/j_max is smallest at a = (j_max √S / 2)^(2/3):
    # for short moves or low jerk bounds, accelerating less is faster.
    a_best = (limits.j_max * math.sqrt(S) / 2.0) ** (2.0 / 3.0)
    if accel_fraction is not None and not 0.0 < accel_fraction <= 1.0:
        raise PlanningError(f"time-optimal law: accel_fraction {accel_fraction} must be in (0, 1]")
    # The search starts at 99 % of the bounds: at 100 % the rounds of speed-cap lowering that
    # follow the jerk filter settle lower (0.1200 s against 0.1198 s one way at 147 m/s², 1e6).
    fraction = min(0.99, a_best / limits.a_max) if accel_fraction is None else accel_fraction
    best = _solve_at(pc0, path, fraction, limits.j_max, ds, max_rounds)
    if accel_fraction is None:
        # When the filter's added time is a sizeable part of the motion, accelerating less can
        # be faster (corners make the optimum lower than the formula's): search downwards while
        # the duration improves.
        while 2.0 * fraction * limits.a_max / limits.j_max > 0.05 * best.duration:
            fraction *= 0.8
            try:
                cand = _solve_at(pc0, path, fraction, limits.j_max, ds, max_rounds)
            except PlanningError:
                break
            if cand.duration >= best.duration:
                break
            best = cand
        # At low jerk bounds the filter's added time makes constant-jerk pulses faster: the
        # adaptive law is a candidate too, when it meets every limit (checked the same way).
        pulse = _pulse_candidate(path, pc0)
        if pulse is not None and pulse.duration < best.duration:
            _, use = pc0.use_profile(pulse, path)
            if use.max() <= 1.0:
                return pulse
    return best


def cartesian_jerk_peak(path: CompositePath, law: TimeLaw, step: float = 1e-5) -> float:
    """Largest ‖x⃛‖ = ‖p' s⃛ + 3 p'' ṡ s̈ + p''' ṡ³‖ [m/s³] of ``law`` on ``path``.

    Evaluated every ``step`` [s] and on both sides of every break of a ``CubicLaw`` (where s⃛
    jumps).
    """
    t = np.linspace(0.0, law.duration, max(2, math.ceil(law.duration / step) + 1))
    if isinstance(law, CubicLaw):
        b = law.t - law.t[0]
        eps = 1e-12 * max(1.0, law.duration)
        t = np.concatenate(
            [t, np.clip(b - eps, 0, law.duration), np.clip(b + eps, 0, law.duration)]
        )
    s, v, a, j = law.evaluate(t)
    e = path.evaluate(s)
    jerk = e.dp * j[:, None] + 3 * e.ddp * (v * a)[:, None] + e.dddp * (v**3)[:, None]
    return float(np.linalg.norm(jerk, axis=1).max())


def _cartesian_jerk_bounded(
    path: CompositePath,
    config: RobotConfig,
    limits: ToppLimits,
    kin: RobotModel,
    dyn: DynamicModel,
    payload: Payload | None,
    ds: float,
    max_rounds: int,
    accel_fraction: float | None,
) -> TimeLaw:
    """The time-optimal law whose Cartesian jerk stays within ``limits.cartesian_jerk``.

    The curvature terms of the Cartesian jerk fall with the path speed and acceleration, which
    fall with the path-jerk bound: bisect the path-jerk bound (log scale, 1 % resolution) for
    the largest one whose law keeps ‖x⃛‖ ≤ the bound (measured by ``cartesian_jerk_peak``).
    """
    cj = limits.cartesian_jerk
    assert cj is not None
    if not (math.isfinite(cj) and cj > 0):
        raise PlanningError(f"time-optimal law: cartesian_jerk {cj} must be finite and > 0")

    def solve(j: float) -> tuple[TimeLaw, float]:
        lim = replace(limits, j_max=j, cartesian_jerk=None)
        law = time_optimal_law(
            path, config, lim, kin=kin, dyn=dyn, payload=payload, ds=ds,
            max_rounds=max_rounds, accel_fraction=accel_fraction,
        )  # fmt: skip
        return law, cartesian_jerk_peak(path, law)

    def ok(peak: float) -> bool:
        return peak <= cj * (1 + LIMIT_TOLERANCE)

    hi = limits.j_max
    law, peak = solve(hi)
    if ok(peak):
        return law
    lo = hi
    for _ in range(20):  # a path-jerk bound low enough
        lo /= 4.0
        law, peak = solve(lo)
        if ok(peak):
            break
    else:
        raise PlanningError(
            f"time-optimal law: no path-jerk bound down to {lo:.3g} m/s³ keeps the Cartesian "
            f"jerk within {cj:.3g} m/s³ (still {peak:.3g})"
        )
    best = law
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        cand, peak = solve(mid)
        if ok(peak):
            lo, best = mid, cand
        else:
            hi = mid
    return best


def _pulse_candidate(path: CompositePath, pc: PathConstraints) -> TimeLaw | None:
    """The adaptive constant-jerk law on ``path`` at the same a_max, or None if it has none."""
    try:
        return adaptive_law_on_path(path, pc.a_max)
    except PlanningError:
        return None


def _local_factor(s: F64, s_chk: F64, ratio: F64, power: float, reach: int) -> F64:
    """Per-node factor ≤ 1 (n,) that brings uses ``ratio`` > 1 at ``s_chk`` back under 1.

    0.995 / ratio**power at the node of each violation, spread ``reach`` nodes each side.
    """
    need = np.ones(s.size)
    bad = ratio > 1.0
    idx = np.clip(np.searchsorted(s, s_chk[bad]), 0, s.size - 1)
    np.minimum.at(need, idx, 0.995 / ratio[bad] ** power)
    return minimum_filter1d(need, size=2 * reach + 1, mode="nearest")


#: The first round caps the speed in curves at the centripetal limit of this fraction of a_max.
#: The jerk filter averages the speed over T_j, so a profile that meets the curvature's speed
#: limit exactly exceeds it after filtering (by 3-7 % of a_max at clothoid corners); the local
#: lowering of the next round then slowed a wide stretch around each corner. Capped at 0.9 up
#: front, one round usually held on the Adept cycle (one way 121.16 ms instead of 122.82, 2 mm
#: grid), but never on the conveyor cycles: their 14 mm corners at the lift still exceeded
#: a_max by 0.8-1.2 % after filtering, and every move took a second round. At 0.87 every
#: conveyor move holds in one round: cycles 419.2 ms instead of 420.8 on average, CPU per plan
#: p50/p99 26.8/36.8 ms instead of 30.5/52.3 (bench_conveyor --planning 100 prints both in one
#: run); the Adept round trip 242.4 ms instead of 242.3 (bench_motion).
CURVE_PRECAP = 0.87


def _solve_at(
    pc0: PathConstraints,
    path: CompositePath,
    fraction: float,
    j_max: float,
    ds: float,
    max_rounds: int,
) -> CubicLaw:
    """The profile with accelerations scaled by ``fraction``, box-filtered for ``j_max``."""
    s = pc0.s
    S = float(s[-1])
    steps = np.diff(s)
    pc = pc0.derated(fraction)
    # |s̈| ≤ a_max·fraction, so |s⃛| ≤ j_max (0.05 % margin against rounding at the bound)
    T_j = 2.0005 * pc.a_max / j_max
    cap = pc.v_cap.copy()
    g_eff = np.maximum(pc.cart_gamma - pc.cart_beta**2 / pc.cart_alpha, 0.0)
    with np.errstate(divide="ignore"):
        # (no filter to speak of, as for the acceleration-only bound: nothing mixes, no cap)
        precap = CURVE_PRECAP if T_j > 1e-6 else 1.0
        v_curve = np.where(g_eff > 0, (precap * pc.a_max**2 / g_eff) ** 0.25, np.inf)
    cap = np.minimum(cap, v_curve)
    worst = np.inf
    for _ in range(max_rounds):
        vb = pc.reversed().max_accel_pass(cap[::-1])[::-1]  # maximal deceleration
        v = pc.max_accel_pass(np.minimum(cap, vb))
        vm = v[:-1] + v[1:]
        if np.any(vm <= 0):
            k = int(np.argmax(vm <= 0))
            raise PlanningError(
                f"time-optimal law: the limits stop the motion at s = {s[k]:.4f} m of {S:.4f} m"
            )
        acc = (v[1:] ** 2 - v[:-1] ** 2) / (2 * steps)  # constant on each interval
        tk = np.concatenate([[0.0], np.cumsum(2 * steps / vm)])
        law = _box_filtered(tk, s, v, acc, T_j)
        # the dynamic uses are computed only once the kinematic ones hold (NaN until then:
        # the round's corrections then come from the kinematic ones alone)
        s_chk, ratios = pc0.use_by_constraint(law, path, kinematic_first=True, screen=True)
        worst_name, worst = max(
            ((k, float(np.nanmax(r, initial=0.0))) for k, r in ratios.items()),
            key=lambda kv: kv[1],
        )
        if worst <= 1.0 + LIMIT_TOLERANCE:
            return law
        # The filter carried speed or acceleration from one place into a tighter one. Fix it
        # where it happened, over the distance the filter mixes (v T_j each side):
        reach = math.ceil(float(v.max()) * T_j / ds) + 1
        # - torque / joint-acceleration rows (loads linear in s̈): lower those rows' limits
        #   there, which lowers s̈ and, where a row then bounds the speed, the speed cap;
        lim = pc.rows_lim
        for name, cols in (("torque", slice(0, 4)), ("joint acceleration", slice(4, 8))):
            if np.nanmax(ratios[name], initial=0.0) > 1.0:
                lim = lim.copy()
                lim[:, cols] *= _local_factor(s, s_chk, ratios[name], 1.0, reach)[:, None]
        if lim is not pc.rows_lim:
            pc = replace(pc, rows_lim=lim).with_torque_cap()
            cap = np.minimum(cap, pc.v_cap)
        # - Cartesian acceleration, joint speed, jerk: lower the speed cap (loads ~ v², hence
        #   the square root).
        other = np.maximum.reduce(
            [ratios[k] for k in ("cartesian acceleration", "joint speed", "path jerk")]
        )
        if other.max() > 1.0:
            need = _local_factor(s, s_chk, other, 0.5, reach)
            cap = np.minimum(cap, np.where(need < 1.0, v * need, cap))
    raise PlanningError(
        f"time-optimal law: {worst_name} still exceeded by {100 * (worst - 1):.3g} % after "
        f"{max_rounds} rounds of lowering the speed cap"
    )


def time_scaled(law: CubicLaw, duration: float) -> CubicLaw:
    """``law`` slowed down uniformly to last ``duration`` [s] (≥ its own): t' = k t, k ≥ 1.

    s(t) keeps its values at the scaled times; v, a and s⃛ scale by 1/k, 1/k², 1/k³, so every
    load that grows with speed or acceleration only decreases.
    """
    k = duration / law.duration
    if k < 1.0 - 1e-12:
        raise PlanningError(
            f"time scaling: {law.duration:.6f} s cannot be sped up to {duration:.6f} s"
        )
    t0 = law.t[0]
    return CubicLaw(t0 + (law.t - t0) * k, law.s, law.v / k, law.a / k**2, law.j / k**3)


def torque_minimal_law(
    path: CompositePath,
    config: RobotConfig,
    duration: float,
    limits: ToppLimits = ToppLimits(),
    *,
    kin: RobotModel | None = None,
    dyn: DynamicModel | None = None,
    payload: Payload | None = None,
    ds: float = 2.5e-4,
    rel_tol: float = 1e-4,
) -> tuple[CubicLaw, float]:
    """The law on ``path`` that takes ``duration`` [s] with the smallest peak motor torque.

    The time-optimal law under a torque limit τ (``limits`` otherwise: acceleration, jerk, joint
    speed and acceleration still hold) is the fastest motion whose peak torque is ≤ τ; its
    duration falls as τ grows. τ is found by bisection until the law just takes ``duration``
    (relative width ``rel_tol``), and the law at the upper end is then slowed uniformly to
    ``duration`` exactly (``time_scaled``: loads only fall). With ``limits`` out of the way
    (large a_max and j_max) this is the physical bound: no law on this path is faster at a
    lower peak torque, up to the grid ``ds`` (refine it until the torque stops moving).

    Returns:
        (law, τ) with τ [N·m] the torque limit the law was solved under (its achieved peak is
        at most τ; measure it on the resolved trajectory).

    Raises:
        PlanningError: ``duration`` is shorter than the fastest law under ``limits`` (names
            both), or the path cannot be solved.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise PlanningError(f"torque-minimal law: duration {duration} s must be finite and > 0")
    kin = kin or robot_kinematics(config)
    dyn = dyn or robot_dynamics(config, kin)
    hi = limits.joint_limits(config).torque

    def solve(tau: float) -> CubicLaw | None:
        try:
            return time_optimal_law(
                path, config, replace(limits, torque=tau), kin=kin, dyn=dyn, payload=payload, ds=ds
            )
        except PlanningError:
            return None  # this torque cannot even hold the path (gravity, friction)

    best = solve(hi)
    if best is None or best.duration > duration:
        fastest = "no law" if best is None else f"the fastest law takes {best.duration:.5f} s"
        raise PlanningError(
            f"torque-minimal law: {duration:.5f} s is too short: under the limits "
            f"(torque {hi:.1f} N m, a_max {limits.a_max}, j_max {limits.j_max}) {fastest}"
        )
    lo = 0.0
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        law = solve(mid)
        if law is not None and law.duration <= duration:
            hi, best = mid, law
        else:
            lo = mid
    return time_scaled(best, duration), hi
