"""The drone's body, when it has one (``sim.dynamics: quadrotor``): the quadrotor's physical constants,
its cascaded controller's gains, and the wind. Each field's comment says what it is and where its
value comes from (``avoid config --explain``, docs/config.md); the model itself is in
avoidcli/sim/quadrotor.py and docs/simulator.md.

The constants are a Crazyflie 2.x's, as gym-pybullet-drones flies it (its assets/cf2x.urdf, from
Forster's system identification, ETH Zurich 2015, and Landry's, MIT 2015); the motors' time
constants are Gazebo's motor model's (gazebo_motor_model of RotorS and PX4's SITL, the simulator the
paper flew in); the controller's gains follow PX4's multicopter defaults where PX4 has one.
"""

from __future__ import annotations

from dataclasses import dataclass

from avoidcli.config.checks import require


@dataclass
class QuadrotorConfig:
    """A rigid-body quadrotor (X configuration) and the cascaded controller that flies it from
    the pilot's left, right and straight."""

    mass_kg: float = 0.027  # Crazyflie 2.x (cf2x.urdf)
    arm_m: float = 0.0397  # centre to each rotor (cf2x.urdf); rotors at 45 degrees to the body's axes
    inertia_kg_m2: tuple[float, float, float] = (1.4e-5, 1.4e-5, 2.17e-5)  # about the body's x, y, z (cf2x.urdf)
    thrust_coeff: float = 3.16e-10  # a rotor's thrust per rotor speed squared, N per rpm^2 (cf2x.urdf kf)
    torque_coeff: float = 7.94e-12  # a rotor's drag torque per rotor speed squared, N m per rpm^2 (cf2x.urdf km)
    thrust_to_weight: float = 2.25  # the four rotors' most thrust over the weight (cf2x.urdf)
    drag_coeff_xy: float = 9.1785e-7  # rotor drag in the rotor plane: a force of drag_coeff_xy times the rotors'
    # summed speed (rad/s) times the airspeed along the body's x or y (cf2x.urdf, gym-pybullet-drones' drag)
    drag_coeff_z: float = 10.311e-7  # the same along the body's z (cf2x.urdf)
    motor_up_s: float = 0.0125  # a rotor's first-order time constant speeding up (Gazebo's timeConstantUp)
    motor_down_s: float = 0.025  # and slowing down (Gazebo's timeConstantDown)
    physics_hz: float = 240.0  # integration rate of the body and of the controller (gym-pybullet-drones' default)
    velocity_gain: float = 2.5  # horizontal velocity loop: m/s^2 of acceleration per m/s of error (PX4's
    # MPC_XY_VEL_P_ACC is 1.8; a little stiffer for a 27 g drone)
    velocity_integral: float = 0.4  # its integral gain, m/s^2 per m of accumulated error (PX4's MPC_XY_VEL_I_ACC)
    altitude_gain: float = 1.0  # altitude loop: m/s of climb per m of altitude error (PX4's MPC_Z_P)
    climb_gain: float = 4.0  # climb-rate loop: m/s^2 per m/s (PX4's MPC_Z_VEL_P_ACC)
    climb_integral: float = 2.0  # its integral gain (PX4's MPC_Z_VEL_I_ACC)
    max_tilt_deg: float = 35.0  # the attitude the velocity loop may ask for at most (PX4's MPC_TILTMAX_AIR: 45)
    attitude_bandwidth_rad_s: float = 20.0  # roll and pitch: the attitude loop's natural frequency; its gains
    # are inertia x bandwidth^2 (attitude) and inertia x 2 x damping x bandwidth (rate), a geometric
    # controller on SO(3) (Lee, Leok and McClamroch, CDC 2010)
    yaw_bandwidth_rad_s: float = 10.0  # the yaw loop's natural frequency (yaw torque is the weakest axis)
    damping: float = 0.9  # the attitude and yaw loops' damping ratio

    def __post_init__(self) -> None:
        positive = ("mass_kg", "arm_m", "thrust_coeff", "torque_coeff", "motor_up_s", "motor_down_s")
        for name in positive:
            require(getattr(self, name) > 0, f"sim.quadrotor.{name}", "must be > 0")
        require(all(i > 0 for i in self.inertia_kg_m2), "sim.quadrotor.inertia_kg_m2", "must be 3 values > 0")
        require(self.thrust_to_weight > 1.2, "sim.quadrotor.thrust_to_weight", "must be > 1.2 (it must climb)")
        require(self.drag_coeff_xy >= 0 and self.drag_coeff_z >= 0, "sim.quadrotor.drag_coeff_xy/z", "must be >= 0")
        require(120 <= self.physics_hz <= 2000, "sim.quadrotor.physics_hz", "must lie in [120, 2000] Hz")
        gains = (
            "velocity_gain",
            "altitude_gain",
            "climb_gain",
            "attitude_bandwidth_rad_s",
            "yaw_bandwidth_rad_s",
            "damping",
        )
        for name in gains:
            require(getattr(self, name) > 0, f"sim.quadrotor.{name}", "must be > 0")
        require(
            self.velocity_integral >= 0 and self.climb_integral >= 0,
            "sim.quadrotor.velocity_integral/climb_integral",
            "must be >= 0",
        )
        require(0 < self.max_tilt_deg < 80, "sim.quadrotor.max_tilt_deg", "must lie in (0, 80) degrees")


@dataclass
class WindConfig:
    """The air the quadrotor flies through: a steady wind and gusts. It pushes the body through the rotors'
    drag (``drag_coeff_xy``, ``drag_coeff_z``), so only ``sim.dynamics: quadrotor`` feels it.

    Gusts: on each horizontal axis, white noise through a first-order filter (the Dryden model's
    longitudinal form, H(s) = 1 / (1 + T s) with T = L / V its scale length over the airspeed),
    stationary with standard deviation ``gust_std_mps``, drawn per episode from its seed and world."""

    mean_mps: tuple[float, float] = (0.0, 0.0)  # the steady wind, m/s along the world's x (down the corridor)
    # and y (across it, to the left)
    gust_std_mps: float = 0.0  # the gusts' standard deviation per horizontal axis, m/s; 0 = no gusts
    gust_time_s: float = 1.0  # their correlation time T in seconds (Dryden's L / V: a scale length of a few
    # metres near the ground over the drone's speed)

    def __post_init__(self) -> None:
        require(all(abs(w) <= 15 for w in self.mean_mps), "sim.wind.mean_mps", "must be [x, y] m/s within +-15")
        require(0 <= self.gust_std_mps <= 10, "sim.wind.gust_std_mps", "must lie in [0, 10] m/s")
        require(0.05 <= self.gust_time_s <= 60, "sim.wind.gust_time_s", "must lie in [0.05, 60] s")

    @property
    def blows(self) -> bool:
        """Whether there is any wind at all."""
        return any(self.mean_mps) or self.gust_std_mps > 0
