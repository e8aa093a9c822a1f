"""A drone with a body (``sim.dynamics: quadrotor``): a rigid-body quadrotor, the cascaded controller
that flies it from left, right and straight, the wind that pushes it, and the model of both that the
scripted pilot plans with.

The body (``Quadrotor``), integrated at ``sim.quadrotor.physics_hz`` (240 Hz: 16 steps a 15 Hz tick):

- frames: the world's x down the corridor, y to the left, z up; the body's x forward, y left, z up
  (FLU); the attitude R (body to world), yaw-pitch-roll ``R = Rz(yaw) Ry(pitch) Rx(roll)``, pitch
  positive nose down;
- four rotors in an X at ``arm_m``, each a first-order motor (``motor_up_s`` speeding up,
  ``motor_down_s`` slowing down, exact over a step) whose thrust and drag torque grow with the rotor
  speed squared (``thrust_coeff``, ``torque_coeff``);
- rotor drag (gym-pybullet-drones' model): in the body frame ``-drag_coeff * (summed rotor speed in
  rad/s) * airspeed``, the airspeed the body's velocity less the wind's;
- Newton and Euler: ``m dv/dt = R (0, 0, thrust) + R drag - m g z``, ``J dw/dt = torque - w x J w``,
  semi-implicit Euler (velocities first, then positions and ``R <- R exp(w dt)`` by Rodrigues).

The controller, at the same rate, cascaded as PX4's multicopter controller is:

1. the command, once a tick, moves the heading reference by the paper's rule (``step_heading``: left
   and right turn it by a step, straight returns it towards 0): a yaw-rate setpoint of plus or minus
   the turn rate, or the rate back to 0;
2. the velocity loop: the forward-speed setpoint ``sim.speed_mps`` along the body's heading (no sideways
   speed) and the altitude ``sim.altitude_m`` (altitude, then climb-rate loops), a PI controller with
   the drag at hover fed forward, asks for an acceleration, tilted at most ``max_tilt_deg``;
3. the attitude loop: that thrust direction at the heading reference (yaw-pitch-roll, so the heading
   seen from above is the reference), a geometric controller on SO(3) (Lee, Leok and McClamroch
   2010) with the yaw rate fed forward;
4. the mixer: collective thrust and the three torques to the four rotors' thrusts, clipped to
   [0, thrust_to_weight x weight / 4].

The wind (``Gusts``): ``sim.wind.mean_mps`` plus, per horizontal axis, a first-order Gauss-Markov
process (the Dryden model's longitudinal filter) of standard deviation ``gust_std_mps`` and time
constant ``gust_time_s``, one value a tick, drawn from ``[WIND, world, seed]`` (avoidcli/sim/sensor.py's
streams): the same episode, the same gusts, whatever flies beside it.

The pilot's model (``ClosedLoopModel``): the heading follows its reference as the yaw loop's
second-order response (natural frequency ``yaw_bandwidth_rad_s``, ``damping``, the rate fed forward),
exact over a tick; the horizontal velocity follows the forward-speed setpoint along the heading through
the velocity loop's PI (``velocity_gain``, ``velocity_integral``, its integral counted from now) and
the attitude loop's second-order lag (``attitude_bandwidth_rad_s``, ``damping``). The wind is taken as
absent: what it leaves out is what the teacher's ceiling on the dynamics families measures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from avoidcli.config import SimConfig
from avoidcli.sim.pose import Pose, step_heading

GRAVITY = 9.80665  # m/s^2 (gym-pybullet-drones' G)
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
WIND = 3  # the gusts' random stream (after the sensor's DRIFT, NOISE and DROP)


class Quadrotor:
    """One quadrotor and its controller (module docstring). ``reset`` puts it in steady flight at a pose
    (trimmed for a wind); ``tick(command, wind)`` flies one control tick; ``pose`` is where it is, attitude included."""

    def __init__(self, sim: SimConfig):
        q = sim.quadrotor
        self.sim, self.q = sim, q
        self.substeps = max(1, int(round(q.physics_hz / sim.control_hz)))
        self.tick_s = 1.0 / sim.control_hz
        self.dt = self.tick_s / self.substeps  # the tick split exactly
        self.m, (self.jx, self.jy, self.jz) = q.mass_kg, q.inertia_kg_m2
        self.kf, self.c = q.thrust_coeff, q.torque_coeff / q.thrust_coeff
        self.a = q.arm_m / math.sqrt(2.0)  # each rotor's offset along the body's x and y
        self.f_max = q.thrust_to_weight * self.m * GRAVITY / 4.0
        a, c = self.a, self.c
        # rotors: 0 front left, 1 rear left, 2 rear right, 3 front right; 0 and 2 turn one way, 1 and 3 the other
        mix = np.array([[1, 1, 1, 1], [a, a, -a, -a], [-a, a, a, -a], [-c, c, -c, c]], dtype=np.float64)
        self.unmix = tuple(tuple(float(v) for v in row) for row in np.linalg.inv(mix))
        self.up = 1.0 - math.exp(-self.dt / q.motor_up_s)
        self.down = 1.0 - math.exp(-self.dt / q.motor_down_s)
        wa, wy, z = q.attitude_bandwidth_rad_s, q.yaw_bandwidth_rad_s, q.damping
        self.k_att = (self.jx * wa * wa, self.jy * wa * wa, self.jz * wy * wy)
        self.k_rate = (self.jx * 2 * z * wa, self.jy * 2 * z * wa, self.jz * 2 * z * wy)
        self.hover_rpm = math.sqrt(self.m * GRAVITY / (4.0 * self.kf))
        # the rotor drag at hover, per m/s of airspeed: fed forward by the velocity loop
        self.drag_hover = q.drag_coeff_xy * 4.0 * self.hover_rpm * RPM_TO_RAD_S
        self.tan_tilt = math.tan(math.radians(q.max_tilt_deg))
        self.step_rad = math.radians(sim.turn_step_deg)
        self.limit_rad = math.radians(sim.heading_limit_deg)

    def reset(self, pose: Pose, speed_mps: float | None = None, wind: tuple[float, float] = (0.0, 0.0)) -> None:
        """Steady flight at ``pose`` (its x, y and heading; ``sim.altitude_m``) in the wind ``wind``: the
        forward speed along the heading (``sim.speed_mps``, or ``speed_mps``: 0 hovers), tilted just
        enough against the drag of that airspeed, the rotors at the thrust that holds it and the velocity
        loop's integral holding what its feedforward of still air leaves out."""
        self.speed = v = self.sim.speed_mps if speed_mps is None else float(speed_mps)
        h = pose.heading_rad
        vx, vy = v * math.cos(h), v * math.sin(h)
        d, m = self.drag_hover, self.m
        fx, fy, fz = d * (vx - wind[0]), d * (vy - wind[1]), m * GRAVITY
        b1, b2, b3 = thrust_frame(fx, fy, fz, h)
        self.R = [b1[0], b2[0], b3[0], b1[1], b2[1], b3[1], b1[2], b2[2], b3[2]]
        self.p = [pose.x_m, pose.y_m, self.sim.altitude_m]
        self.v = [vx, vy, 0.0]
        self.w = [0.0, 0.0, 0.0]  # body rates
        self.rpm = [math.sqrt(math.sqrt(fx * fx + fy * fy + fz * fz) / 4.0 / self.kf)] * 4
        ki = self.q.velocity_integral
        # the velocity loop's (x, y) and the climb loop's: ki x integral = the wind's drag, d w / m
        self.integral = [-d * wind[0] / m / ki if ki else 0.0, -d * wind[1] / m / ki if ki else 0.0, 0.0]
        self.heading_ref, self.setpoint, self.ref_rate = h, h, 0.0

    @property
    def pose(self) -> Pose:
        r = self.R
        return Pose(
            self.p[0],
            self.p[1],
            math.atan2(r[3], r[0]),
            z_m=self.p[2],
            roll_rad=math.atan2(r[7], r[8]),
            pitch_rad=math.asin(max(-1.0, min(1.0, -r[6]))),
        )

    @property
    def yaw_rate(self) -> float:
        """The heading's rate of change, rad/s (the body rates about the world's z)."""
        r, w = self.R, self.w
        return r[6] * w[0] + r[7] * w[1] + r[8] * w[2]

    def tick(self, command: int | None, wind: tuple[float, float]) -> None:
        """One control tick: the command moves the heading reference (None: it stays where it is, for a
        step response), then ``substeps`` steps of the controller and the body in the wind ``wind``
        (m/s along x and y, held over the tick)."""
        start = self.heading_ref
        ref = start if command is None else step_heading(float(start), int(command), self.step_rad, self.limit_rad)
        self.ref_rate = (ref - start) / self.tick_s
        for k in range(self.substeps):
            # the yaw-rate setpoint integrated: the reference moves through the tick, not in one jump
            self.setpoint = start + (ref - start) * (k + 1) / self.substeps
            self._step(self._control(), wind)
        self.heading_ref = ref
        self._orthonormalise()

    def _control(self) -> tuple[float, float, float, float]:
        """The rotors' thrusts (N) the cascaded controller asks for now."""
        r, v, dt, m = self.R, self.v, self.dt, self.m
        q = self.q
        # velocity loop: the forward speed along the body's heading, none sideways; the altitude held
        yaw = math.atan2(r[3], r[0])
        speed = self.speed
        vdx, vdy = speed * math.cos(yaw), speed * math.sin(yaw)
        ex, ey = vdx - v[0], vdy - v[1]
        climb = q.altitude_gain * (self.sim.altitude_m - self.p[2])
        ez = climb - v[2]
        i = self.integral
        i[0] += ex * dt
        i[1] += ey * dt
        i[2] += ez * dt
        ff = self.drag_hover / m
        fx = m * (q.velocity_gain * ex + q.velocity_integral * i[0] + ff * vdx)
        fy = m * (q.velocity_gain * ey + q.velocity_integral * i[1] + ff * vdy)
        fz = max(m * (q.climb_gain * ez + q.climb_integral * i[2] + GRAVITY), 0.2 * m * GRAVITY)
        side = math.hypot(fx, fy)
        if side > fz * self.tan_tilt:  # tilt limit: the vertical force is kept, the horizontal cut
            fx, fy = fx * fz * self.tan_tilt / side, fy * fz * self.tan_tilt / side
        # attitude loop: the thrust along that force at the heading reference (Lee et al. 2010's error)
        b1, b2, b3 = thrust_frame(fx, fy, fz, self.setpoint)
        thrust = fx * r[2] + fy * r[5] + fz * r[8]
        # the attitude error 1/2 vee(Rd^T R - R^T Rd), M = Rd^T R: M[a][b] = (Rd's column a) . (R's column b)
        m21 = b3[0] * r[1] + b3[1] * r[4] + b3[2] * r[7]
        m12 = b2[0] * r[2] + b2[1] * r[5] + b2[2] * r[8]
        m02 = b1[0] * r[2] + b1[1] * r[5] + b1[2] * r[8]
        m20 = b3[0] * r[0] + b3[1] * r[3] + b3[2] * r[6]
        m10 = b2[0] * r[0] + b2[1] * r[3] + b2[2] * r[6]
        m01 = b1[0] * r[1] + b1[1] * r[4] + b1[2] * r[7]
        w, rr = self.w, self.ref_rate
        jx, jy, jz = self.jx, self.jy, self.jz
        ka, kr = self.k_att, self.k_rate
        # the yaw rate fed forward, in the body (rr times the world's z in the body); w x J w cancelled
        tx = -ka[0] * 0.5 * (m21 - m12) - kr[0] * (w[0] - rr * r[6]) + (w[1] * jz * w[2] - w[2] * jy * w[1])
        ty = -ka[1] * 0.5 * (m02 - m20) - kr[1] * (w[1] - rr * r[7]) + (w[2] * jx * w[0] - w[0] * jz * w[2])
        tz = -ka[2] * 0.5 * (m10 - m01) - kr[2] * (w[2] - rr * r[8]) + (w[0] * jy * w[1] - w[1] * jx * w[0])
        f_max = self.f_max
        out = []
        for u0, u1, u2, u3 in self.unmix:
            f = u0 * thrust + u1 * tx + u2 * ty + u3 * tz
            out.append(f_max if f > f_max else (f if f > 0.0 else 0.0))
        return out

    def _step(self, thrusts, wind: tuple[float, float]) -> None:
        """One step of the motors and the body under the rotors' thrusts ``thrusts`` (N) asked for."""
        rpm, kf, dt = self.rpm, self.kf, self.dt
        for k in range(4):
            target = math.sqrt(thrusts[k] / kf)
            rpm[k] += (target - rpm[k]) * (self.up if target > rpm[k] else self.down)
        f0, f1, f2, f3 = (kf * s * s for s in rpm)
        a, c = self.a, self.c
        thrust = f0 + f1 + f2 + f3
        tx, ty, tz = a * (f0 + f1 - f2 - f3), a * (-f0 + f1 + f2 - f3), c * (-f0 + f1 - f2 + f3)
        r, v, w, q = self.R, self.v, self.w, self.q
        ux, uy, uz = v[0] - wind[0], v[1] - wind[1], v[2]  # airspeed, in the world
        spin = (rpm[0] + rpm[1] + rpm[2] + rpm[3]) * RPM_TO_RAD_S
        dbx = -q.drag_coeff_xy * spin * (r[0] * ux + r[3] * uy + r[6] * uz)
        dby = -q.drag_coeff_xy * spin * (r[1] * ux + r[4] * uy + r[7] * uz)
        dbz = -q.drag_coeff_z * spin * (r[2] * ux + r[5] * uy + r[8] * uz) + thrust
        m = self.m
        v[0] += dt * (r[0] * dbx + r[1] * dby + r[2] * dbz) / m
        v[1] += dt * (r[3] * dbx + r[4] * dby + r[5] * dbz) / m
        v[2] += dt * ((r[6] * dbx + r[7] * dby + r[8] * dbz) / m - GRAVITY)
        p = self.p
        p[0] += dt * v[0]
        p[1] += dt * v[1]
        p[2] += dt * v[2]
        jx, jy, jz = self.jx, self.jy, self.jz
        w[0] += dt * (tx - (w[1] * jz * w[2] - w[2] * jy * w[1])) / jx
        w[1] += dt * (ty - (w[2] * jx * w[0] - w[0] * jz * w[2])) / jy
        w[2] += dt * (tz - (w[0] * jy * w[1] - w[1] * jx * w[0])) / jz
        self.R = _rotated(r, w[0] * dt, w[1] * dt, w[2] * dt)

    def _orthonormalise(self) -> None:
        """R kept a rotation (Gram-Schmidt on its columns): the steps' rounding would drift it."""
        r = self.R
        x = (r[0], r[3], r[6])
        nx = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
        x = (x[0] / nx, x[1] / nx, x[2] / nx)
        y = (r[1], r[4], r[7])
        d = x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
        y = (y[0] - d * x[0], y[1] - d * x[1], y[2] - d * x[2])
        ny = math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
        y = (y[0] / ny, y[1] / ny, y[2] / ny)
        z = (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
        self.R = [x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]]


def thrust_frame(fx: float, fy: float, fz: float, yaw: float) -> tuple[tuple, tuple, tuple]:
    """The attitude (its columns b1, b2, b3) that points the thrust along the force (fx, fy, fz) at the
    heading ``yaw``: yaw-pitch-roll ``Rz(yaw) Ry(pitch) Rx(roll)`` with b3 along the force, so that the body's
    x seen from above points exactly along ``yaw`` (the heading is what the pilot commands)."""
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    cy, sy = math.cos(yaw), math.sin(yaw)
    a, b, c = (cy * fx + sy * fy) / n, (-sy * fx + cy * fy) / n, fz / n  # the force in the heading's frame
    sr = -b  # b3 = Rz(yaw) (sin p cos r, -sin r, cos p cos r)
    cr = math.sqrt(max(0.0, 1.0 - sr * sr))
    p = math.atan2(a, c)
    cp, sp = math.cos(p), math.sin(p)
    b1 = (cy * cp, sy * cp, -sp)
    b2 = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
    b3 = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
    return b1, b2, b3


def _rotated(r: list[float], ax: float, ay: float, az: float) -> list[float]:
    """``R exp([a]x)``: R turned by the body-frame rotation vector ``a`` (Rodrigues), row-major."""
    angle2 = ax * ax + ay * ay + az * az
    if angle2 < 1e-24:
        return r
    angle = math.sqrt(angle2)
    s, c1 = math.sin(angle) / angle, (1.0 - math.cos(angle)) / angle2
    # exp([a]x) = I + s [a]x + c1 [a]x^2
    e00, e01, e02 = 1 - c1 * (ay * ay + az * az), -s * az + c1 * ax * ay, s * ay + c1 * ax * az
    e10, e11, e12 = s * az + c1 * ax * ay, 1 - c1 * (ax * ax + az * az), -s * ax + c1 * ay * az
    e20, e21, e22 = -s * ay + c1 * ax * az, s * ax + c1 * ay * az, 1 - c1 * (ax * ax + ay * ay)
    out = []
    for i in (0, 3, 6):
        a, b, c = r[i], r[i + 1], r[i + 2]
        out += (a * e00 + b * e10 + c * e20, a * e01 + b * e11 + c * e21, a * e02 + b * e12 + c * e22)
    return out


class Gusts:
    """The wind of one episode, tick by tick (module docstring): ``at(tick)`` is (x, y) m/s."""

    def __init__(self, sim: SimConfig, world_key: int, seed: int):
        self.cfg = sim.wind
        self.mean = tuple(float(w) for w in self.cfg.mean_mps)
        self.decay = math.exp(-1.0 / (sim.control_hz * self.cfg.gust_time_s))
        self.rng = np.random.default_rng([WIND, world_key, int(seed)])
        self.values: list[tuple[float, float]] = []
        if self.cfg.gust_std_mps > 0:  # the first tick's gust from the stationary distribution
            g = self.cfg.gust_std_mps * self.rng.standard_normal(2)
            self.values.append((float(g[0]), float(g[1])))

    def at(self, tick: int) -> tuple[float, float]:
        if self.cfg.gust_std_mps == 0:
            return self.mean
        s, a = self.cfg.gust_std_mps, self.decay
        while len(self.values) <= tick:  # drawn in tick order, so a flight reset mid-way meets the same gusts
            n = self.rng.standard_normal(2)
            last = self.values[-1]
            g = (a * last[0] + s * math.sqrt(1 - a * a) * n[0], a * last[1] + s * math.sqrt(1 - a * a) * n[1])
            self.values.append((float(g[0]), float(g[1])))
        g = self.values[tick]
        return self.mean[0] + g[0], self.mean[1] + g[1]


@dataclass
class BodyState:
    """What the scripted pilot plans from beyond the pose, under quadrotor dynamics (``Flight.info``)."""

    vx_mps: float
    vy_mps: float
    yaw_rate_rad_s: float
    heading_ref_rad: float

    @classmethod
    def steady(cls, speed_mps: float, heading_rad: float) -> BodyState:
        """Steady straight flight at ``speed_mps`` along ``heading_rad`` (where a state says nothing of the body)."""
        return cls(speed_mps * math.cos(heading_rad), speed_mps * math.sin(heading_rad), 0.0, heading_rad)


class ClosedLoopModel:
    """The quadrotor and its controller as the scripted pilot rolls them out (module docstring).

    Both parts are linear in the state, so a rollout is a few matrix products rather than a loop: the
    heading after tick t is the free response of the heading, its rate and its reference (``free``)
    plus the response to the reference's rates the commands set (lower-triangular over the ticks);
    the velocity after tick t is the velocity loop's response (``velocity``) to the speed setpoint
    along those headings. The references' part depends on the first reference only, so
    it is kept per reference for the pilot's own candidates."""

    def __init__(self, sim: SimConfig):
        q = sim.quadrotor
        self.sim, self.dt = sim, 1.0 / sim.control_hz
        w, z = q.yaw_bandwidth_rad_s, q.damping
        # yaw: d/dt (yaw, rate, ref) = (rate, w^2 (ref - yaw) + 2 z w (ref_rate - rate), ref_rate), the
        # reference moving at the commanded rate through the tick (the controller's setpoint): exact over a
        # tick by the exponential of the augmented matrix [[A, B], [0, 0]]
        aug = np.zeros((4, 4))
        aug[0, 1] = 1.0
        aug[1] = [-w * w, -2 * z * w, w * w, 2 * z * w]
        aug[2, 3] = 1.0
        e = _expm(aug * self.dt)
        self.ad, self.bd = e[:3, :3], e[:3, 3]
        # the velocity loop, per axis, state (v, j, a, da/dt): the acceleration asked, kp (vd - v) + ki j (j
        # the integral of vd - v since now), reached through the attitude loop's second-order lag; the
        # setpoint vd held over the tick
        kp, ki, wa = q.velocity_gain, q.velocity_integral, q.attitude_bandwidth_rad_s
        aug = np.zeros((5, 5))
        aug[0, 2] = 1.0
        aug[1] = [-1.0, 0.0, 0.0, 0.0, 1.0]
        aug[2, 3] = 1.0
        aug[3] = [-wa * wa * kp, wa * wa * ki, -wa * wa, -2 * z * wa, wa * wa * kp]
        e = _expm(aug * self.dt)
        self.av, self.bv = e[:4, :4], e[:4, 4]
        self.step_rad = math.radians(sim.turn_step_deg)
        self.limit_rad = math.radians(sim.heading_limit_deg)
        self._matrices: dict[int, tuple] = {}
        self._forced: dict[tuple, tuple] = {}

    def matrices(self, horizon: int) -> tuple:
        """Per horizon: the free response of (heading, rate, reference) (H, 3, 3), the responses of heading,
        rate and reference to the reference's rates (3, H, H), and the velocity loop's response (H, H) with
        its initial-velocity weights (H,)."""
        if horizon not in self._matrices:
            powers = [np.eye(3)]
            for _ in range(horizon):
                powers.append(self.ad @ powers[-1])
            free = np.array(powers[1:])  # after tick t: Ad^(t+1), of (yaw, rate, ref) now
            impulse = np.array([p @ self.bd for p in powers[:horizon]])  # (H, 3): Ad^j Bd
            lag = np.subtract.outer(np.arange(horizon), np.arange(horizon))  # t - k
            ref = np.where(lag[None] >= 0, impulse[np.maximum(lag, 0)].transpose(2, 0, 1), 0.0)  # (3, H, H)
            vpowers = [np.eye(4)]
            for _ in range(horizon):
                vpowers.append(self.av @ vpowers[-1])
            vimpulse = np.array([(p @ self.bv)[0] for p in vpowers[:horizon]])  # v after j more ticks
            velocity = np.where(lag >= 0, vimpulse[np.maximum(lag, 0)], 0.0)
            # the velocity now, its integral since now 0, its acceleration the steady turn's (taken as 0)
            v0 = np.array([p[0, 0] for p in vpowers[1:]])
            self._matrices[horizon] = (free, ref, velocity, v0)
        return self._matrices[horizon]

    def forced(self, plans: np.ndarray, ref0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The references' part of every plan's heading and heading rate after each tick (C, H), and the
        references themselves: they depend on the plans and the first reference only."""
        key = (plans.shape, hash(plans.tobytes()), round(ref0, 9))
        hit = self._forced.get(key)
        if hit is None:
            n, horizon = plans.shape
            refs, rates = np.empty((n, horizon)), np.empty((n, horizon))
            ref = np.full(n, ref0)
            for t in range(horizon):
                new = step_heading(ref, plans[:, t], self.step_rad, self.limit_rad)
                refs[:, t], rates[:, t], ref = new, (new - ref) / self.dt, new
            free, m, _, _ = self.matrices(horizon)
            yaw = rates @ m[0].T + free[:, 0, 2] * ref0
            rate = rates @ m[1].T + free[:, 1, 2] * ref0
            if len(self._forced) > 8192:
                self._forced.clear()
            hit = self._forced[key] = (yaw, rate, refs)
        return hit

    def rollout(self, plans: np.ndarray, x: float, y: float, heading: float, body: BodyState):
        """Every plan's (C, H) commands flown from this state: x and y after each tick (C, H), the
        heading at the end (C,) and the body's state at the end (arrays of (C,), for latency's queue)."""
        free, _, velocity, v0 = self.matrices(plans.shape[1])
        yaw_forced, rate_forced, refs = self.forced(plans, body.heading_ref_rad)
        yaw = yaw_forced + free[:, 0, 0] * heading + free[:, 0, 1] * body.yaw_rate_rad_s
        speed, dt = self.sim.speed_mps, self.dt
        vx = (speed * np.cos(yaw)) @ velocity.T + v0 * body.vx_mps
        vy = (speed * np.sin(yaw)) @ velocity.T + v0 * body.vy_mps
        # positions: the trapezoid of the velocities before and after each tick
        px = x + 0.5 * dt * np.cumsum(vx + np.concatenate([np.full((len(vx), 1), body.vx_mps), vx[:, :-1]], 1), 1)
        py = y + 0.5 * dt * np.cumsum(vy + np.concatenate([np.full((len(vy), 1), body.vy_mps), vy[:, :-1]], 1), 1)
        rate = rate_forced[:, -1] + free[-1, 1, 0] * heading + free[-1, 1, 1] * body.yaw_rate_rad_s
        return px, py, yaw[:, -1], BodyState(vx[:, -1], vy[:, -1], rate, refs[:, -1])


def _expm(a: np.ndarray) -> np.ndarray:
    """The matrix exponential by scaling and squaring of its Taylor series (small, well-conditioned ``a``)."""
    k = max(0, int(math.ceil(math.log2(max(np.abs(a).sum(axis=1).max(), 1e-12)))) + 4)
    b = a / 2**k
    total, term = np.eye(len(a)), np.eye(len(a))
    for i in range(1, 16):
        term = term @ b / i
        total = total + term
    for _ in range(k):
        total = total @ total
    return total
