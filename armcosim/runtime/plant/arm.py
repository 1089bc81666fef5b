"""The arm with load of eq. (1), one joint or two coupled joints (Fig. 8), as fixed-step models.

One joint:  (m1 + m2) θ̈ + b θ̇ + (m̃1 l1 + m̃2 l2) g sin θ = u + τ + d + τf
with m̃1 g l1 = k (Table I), m2 = m̃2 l2² for a point load. ``linear`` mode is exactly model (4),
m θ̈ + b θ̇ + k θ = u + τ + d (the load then belongs to d, eq. 3), advanced by the exact ZOH
solution for inputs held over the step, so a discrete observer built on the same model sees no
mismatch. ``nonlinear`` mode integrates eq. (1) with RK4 sub-steps.

Two joints: a planar two-link arm in the vertical plane, angles from the hanging vertical, relative
joint angle q2; each joint's own inertia and gravity stiffness are Table I's m and k (link masses
follow from a chosen centre of mass lc), the load is a point mass at the end of link 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import paper
from ..numerics import expm

G = 9.8  # the paper uses g = 9.8 m/s²
MAX_RK4_STEP = 1e-3  # s: a longer communication step is cut into RK4 steps no longer than this


def rk4_steps(h: float, substeps: int) -> int:
    """RK4 steps for a communication step h: ``substeps``, more if each would exceed MAX_RK4_STEP."""
    return max(substeps, math.ceil(h / MAX_RK4_STEP - 1e-9))


def friction_torque(v: float, coulomb: float, stribeck: float, v_stribeck: float, v_smooth: float) -> float:
    """Smooth Coulomb + Stribeck friction opposing velocity v (zero when both levels are 0)."""
    if coulomb == 0.0 and stribeck == 0.0:
        return 0.0
    level = coulomb + (stribeck - coulomb) * math.exp(-((v / v_stribeck) ** 2)) if stribeck > 0 else coulomb
    return -level * math.tanh(v / v_smooth)


def saturate(u: float, limit: float) -> float:
    """u clipped to ±limit (limit 0: no limit), the motor's torque limit."""
    return u if limit <= 0 else min(max(u, -limit), limit)


@dataclass
class ArmParams:
    """The 1-DOF arm with its load (eq. 1, Table I), the friction model, the motor limit and the integration sub-
    steps."""
    m: float = paper.M
    b: float = paper.B
    k: float = paper.K
    load_mass: float = 8.8
    load_arm: float = 0.91
    load_inertia: float = -1.0  # < 0: point mass, m2 = m̃2 l2²
    linear: bool = False
    coulomb: float = 0.0
    stribeck: float = 0.0
    v_stribeck: float = 0.05
    v_smooth: float = 1e-3
    torque_limit: float = 0.0  # motor limit at the joint, 0 = none
    substeps: int = 4
    theta0: float = 0.0
    omega0: float = 0.0

    def problems(self) -> list[str]:
        """Every parameter out of its range, each naming the parameter and the range."""
        out = []
        for name in ("m", "b", "k", "v_stribeck", "v_smooth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                out.append(f"{name} = {v!r}: must be finite and > 0")
        for name in ("load_mass", "load_arm", "coulomb", "stribeck", "torque_limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                out.append(f"{name} = {v!r}: must be finite and >= 0")
        if not math.isfinite(self.load_inertia):
            out.append("load_inertia must be finite (< 0 selects a point mass)")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 10000):
            out.append(f"substeps = {self.substeps!r}: must be an integer 1..10000")
        for name in ("theta0", "omega0"):
            if not math.isfinite(getattr(self, name)):
                out.append(f"{name} must be finite")
        return out

    @property
    def m2(self) -> float:
        """The load's inertia about the joint: the point mass m̃2 l2² unless load_inertia is given."""
        return self.load_mass * self.load_arm**2 if self.load_inertia < 0 else self.load_inertia


class Arm1Dof:
    """One joint with its load, eq. (1), or model (4) in ``linear`` mode; ``step`` advances the
    state over one communication step.

    Parameters
    ----------
    params : ArmParams
        Table I, the load, friction, torque limit, initial state and the mode.

    Raises
    ------
    ValueError
        A parameter out of its range, named.
    """

    def __init__(self, params: ArmParams):
        problems = params.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.p = params
        self._zoh: tuple | None = None
        self.reset()

    def reset(self) -> None:
        # the state as two Python floats: a 2-state model is faster without numpy calls per step
        """Back to the initial angle and rate, nothing applied yet."""
        self.theta, self.omega = float(self.p.theta0), float(self.p.omega0)
        self.applied = 0.0

    @property
    def x(self) -> np.ndarray:
        """The state [θ, θ̇]."""
        return np.array([self.theta, self.omega])

    def accel(self, theta: float, omega: float, torque: float) -> float:
        """θ̈ of eq. (1) (or of the linear model (4)) for one torque at the joint."""
        p = self.p
        if p.linear:
            return (torque - p.b * omega - p.k * theta) / p.m
        tf = friction_torque(omega, p.coulomb, p.stribeck, p.v_stribeck, p.v_smooth)
        gravity = (p.k + p.load_mass * G * p.load_arm) * math.sin(theta)
        return (torque + tf - p.b * omega - gravity) / (p.m + p.m2)

    def _linear_foh(self, h: float) -> tuple[list, list, list]:
        """Exact step for a torque r(t) = r0 + ṙ t over [0, h): x⁺ = Φ x + Γ0 r0 + Γ1 ṙ."""
        if self._zoh is None or self._zoh[0] != h:
            p = self.p
            M = np.zeros((4, 4))
            M[0, 1] = 1.0
            M[1, 0], M[1, 1], M[1, 2] = -p.k / p.m, -p.b / p.m, 1.0 / p.m
            M[2, 3] = 1.0
            E = expm(M * h)
            # plain floats: a 2-state update is faster in Python arithmetic than in numpy calls
            self._zoh = (h, E[:2, :2].ravel().tolist(), E[:2, 2].tolist(), E[:2, 3].tolist())
        return self._zoh[1], self._zoh[2], self._zoh[3]

    def step(self, u: float, tau: float, d: float, h: float, tau_rate: float = 0.0) -> None:
        """Advance by h; u and d are held, the human torque ramps as τ + tau_rate·(t − t_k).

        Parameters
        ----------
        u : float
            Motor torque command (N·m), saturated at the torque limit.
        tau : float
            Human torque at the start of the step (N·m).
        d : float
            Disturbance and process-noise torque (N·m).
        h : float
            Step (s).
        tau_rate : float
            Slope of the human torque over the step (N·m/s).
        """
        u = saturate(u, self.p.torque_limit)
        self.applied = u
        torque = u + tau + d
        if self.p.linear:
            Phi, Gam0, Gam1 = self._linear_foh(h)
            th, om = self.theta, self.omega
            self.theta = Phi[0] * th + Phi[1] * om + Gam0[0] * torque + Gam1[0] * tau_rate
            self.omega = Phi[2] * th + Phi[3] * om + Gam0[1] * torque + Gam1[1] * tau_rate
            return
        n = rk4_steps(h, self.p.substeps)
        dt = h / n
        th, om = self.theta, self.omega
        f = self.accel
        for i in range(n):
            t0 = torque + tau_rate * i * dt
            tm = t0 + tau_rate * 0.5 * dt
            t1 = t0 + tau_rate * dt
            k1t, k1o = om, f(th, om, t0)
            k2t, k2o = om + 0.5 * dt * k1o, f(th + 0.5 * dt * k1t, om + 0.5 * dt * k1o, tm)
            k3t, k3o = om + 0.5 * dt * k2o, f(th + 0.5 * dt * k2t, om + 0.5 * dt * k2o, tm)
            k4t, k4o = om + dt * k3o, f(th + dt * k3t, om + dt * k3o, t1)
            th += dt / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t)
            om += dt / 6.0 * (k1o + 2 * k2o + 2 * k3o + k4o)
        self.theta, self.omega = th, om



@dataclass
class Arm2Params:
    """The 2-DOF arm of Fig. 8 (right), the load at the end of link 2."""
    m: float = paper.M  # each joint's own inertia about its axis (Table I)
    b: float = paper.B
    k: float = paper.K  # each link's gravity stiffness m̃ g lc
    lc: float = 0.3  # centre of mass of each link from its joint (m)
    link1: float = 0.455  # length of link 1 (m): the elbow
    link2: float = 0.455  # length of link 2 (m): the load
    load_mass: float = 8.8
    coulomb: float = 0.0
    stribeck: float = 0.0
    v_stribeck: float = 0.05
    v_smooth: float = 1e-3
    torque_limit: float = 0.0
    substeps: int = 4
    theta1_0: float = 0.0
    theta2_0: float = 0.0

    def problems(self) -> list[str]:
        """Every parameter out of its range, each naming the parameter and the range."""
        out = []
        for name in ("m", "b", "k", "lc", "link1", "link2", "v_stribeck", "v_smooth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                out.append(f"{name} = {v!r}: must be finite and > 0")
        for name in ("load_mass", "coulomb", "stribeck", "torque_limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                out.append(f"{name} = {v!r}: must be finite and >= 0")
        if not out and self.link_mass * self.lc**2 >= self.m:  # the C kind's order: once each value is sound
            out.append(f"lc = {self.lc}: too long for m = {self.m} and k = {self.k} (link inertia would be < 0)")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 10000):
            out.append(f"substeps = {self.substeps!r}: must be an integer 1..10000")
        return out

    @property
    def link_mass(self) -> float:
        """The mass carried at the end of link 2 (the link's own and the load's)."""
        return self.k / (G * self.lc)


class Arm2Dof:
    """Two coupled joints (Fig. 8 right); ``step`` takes 2-vectors, inputs held over the step.

    The state is kept as four floats and the 2×2 mass matrix solved in closed form: at this size
    numpy's per-call overhead is most of the cost (an RK4 step ran 10× slower on arrays).

    Parameters
    ----------
    params : Arm2Params
        Each joint's Table I values, the link geometry, the load, friction and the torque limit.

    Raises
    ------
    ValueError
        A parameter out of its range, named.
    """

    def __init__(self, params: Arm2Params):
        problems = params.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.p = p = params
        mass = p.link_mass
        self._a = mass * p.link1 * p.lc + p.load_mass * p.link1 * p.link2  # coupling inertia
        self._m22 = p.m + p.load_mass * p.link2**2
        self._m11 = p.m + self._m22 + (mass + p.load_mass) * p.link1**2  # without the 2 a cos q2 term
        self._g1 = p.k + (mass + p.load_mass) * G * p.link1
        self._g2 = p.k + p.load_mass * G * p.link2
        self.reset()

    def reset(self) -> None:
        """Back to the initial angles, at rest."""
        self.q1, self.q2, self.w1, self.w2 = float(self.p.theta1_0), float(self.p.theta2_0), 0.0, 0.0
        self.applied = (0.0, 0.0)

    @property
    def x(self) -> np.ndarray:
        """The state [θ1, θ2, θ̇1, θ̇2]."""
        return np.array([self.q1, self.q2, self.w1, self.w2])

    def mass_matrix(self, q2: float) -> np.ndarray:
        """The joint-space inertia matrix at the elbow angle q2."""
        c = self._a * math.cos(q2)
        return np.array([[self._m11 + 2 * c, self._m22 + c], [self._m22 + c, self._m22]])

    def accel(self, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float) -> tuple[float, float]:
        """θ̈ from M(q) θ̈ = τ + friction − b θ̇ − Coriolis − gravity, M solved in closed form."""
        p = self.p
        a, m22 = self._a, self._m22
        c2, s2 = math.cos(q2), math.sin(q2)
        m11, m12 = self._m11 + 2 * a * c2, m22 + a * c2
        g2 = self._g2 * math.sin(q1 + q2)
        g1 = self._g1 * math.sin(q1) + g2
        r1 = t1 - p.b * w1 + a * s2 * (2 * w1 * w2 + w2 * w2) - g1
        r2 = t2 - p.b * w2 - a * s2 * w1 * w1 - g2
        if p.coulomb or p.stribeck:
            r1 += friction_torque(w1, p.coulomb, p.stribeck, p.v_stribeck, p.v_smooth)
            r2 += friction_torque(w2, p.coulomb, p.stribeck, p.v_stribeck, p.v_smooth)
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def step(self, u, tau, d, h: float, tau_rate=(0.0, 0.0)) -> None:
        """Advance by h, each input a 2-vector (joint 1, joint 2).

        Parameters
        ----------
        u : sequence of float
            Motor torque commands (N·m), each saturated at the torque limit.
        tau : sequence of float
            Human torques at the start of the step (N·m).
        d : sequence of float
            Disturbance and process-noise torques (N·m).
        h : float
            Step (s).
        tau_rate : sequence of float
            Slopes of the human torques over the step (N·m/s).
        """
        limit = self.p.torque_limit
        u1, u2 = saturate(float(u[0]), limit), saturate(float(u[1]), limit)
        self.applied = (u1, u2)
        c1, c2 = u1 + float(tau[0]) + float(d[0]), u2 + float(tau[1]) + float(d[1])
        r1, r2 = float(tau_rate[0]), float(tau_rate[1])
        n = rk4_steps(h, self.p.substeps)
        dt = h / n
        half = 0.5 * dt
        q1, q2, w1, w2 = self.q1, self.q2, self.w1, self.w2
        f = self.accel
        for i in range(n):
            s = i * dt  # the human torque ramps over the step (first-order hold)
            a1, a2 = c1 + r1 * s, c2 + r2 * s
            m1, m2 = a1 + r1 * half, a2 + r2 * half
            e1, e2 = a1 + r1 * dt, a2 + r2 * dt
            k1a, k1b = f(q1, q2, w1, w2, a1, a2)
            k2a, k2b = f(q1 + half * w1, q2 + half * w2, w1 + half * k1a, w2 + half * k1b, m1, m2)
            v1, v2 = w1 + half * k1a, w2 + half * k1b
            k3a, k3b = f(q1 + half * v1, q2 + half * v2, w1 + half * k2a, w2 + half * k2b, m1, m2)
            u1_, u2_ = w1 + half * k2a, w2 + half * k2b
            k4a, k4b = f(q1 + dt * u1_, q2 + dt * u2_, w1 + dt * k3a, w2 + dt * k3b, e1, e2)
            y1, y2 = w1 + dt * k3a, w2 + dt * k3b
            q1 += dt / 6.0 * (w1 + 2 * v1 + 2 * u1_ + y1)
            q2 += dt / 6.0 * (w2 + 2 * v2 + 2 * u2_ + y2)
            w1 += dt / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a)
            w2 += dt / 6.0 * (k1b + 2 * k2b + 2 * k3b + k4b)
        self.q1, self.q2, self.w1, self.w2 = q1, q2, w1, w2
