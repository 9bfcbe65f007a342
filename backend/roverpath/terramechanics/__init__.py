"""Terramechanics: forces between a rigid wheel and deformable soil (paper §3, Eqs. 7–9).

Modules, one concept each:

* :mod:`.soil` — :class:`SoilParams`, the Bekker and Reece pressure–sinkage laws, the presets
  (:data:`SOIL_PRESETS`, default ``"lunar-regolith-simulant"`` of Ishigami 2007).
* :mod:`.wheel` — :class:`WheelParams` (radius, width).
* :mod:`.kinematics` — slip ratio, slip angle and travel direction from ω, vx, vy.
* :mod:`.contact` — the direct model: σ(θ), τx(θ), τy(θ), j, Rb and the integrated Fx, Fy, Fz,
  torque (:func:`contact.wheel_forces`); the readable reference.
* :mod:`.steady_state` — :func:`solve_sinkage`, the sinkage where Fz equals the wheel load.
* :mod:`.fast` — the numba-compiled model for the simulation's inner loop, held to the direct one.
* :mod:`.table` — the compiled model's values tabulated (filled as needed) and interpolated,
  held to the compiled model: the simulation's default wheel model.

Conventions (used everywhere in this package and in docs/terramechanics.md):

* Wheel frame: x forward along the wheel heading, y to the left, z up along the terrain normal;
  the axle is the y axis and positive spin ω about +y rolls the wheel forward.
* θ is the angle on the rim from the downward vertical through the axle, positive towards the
  front. The contact runs from the exit angle θr ≤ 0 to the entry angle θf > 0.
* Sinkage h (m) is the depth of the lowest rim point below the undisturbed surface; h ≤ 0 is no
  contact.
* Slip ratio s ∈ [−1, 1]: positive driving (rim faster than the ground), negative braking;
  slip angle β = atan(vy/vx) in rad. Both are evaluated in the *travel frame*: when the wheel
  moves backwards (direction −1) x is mirrored, the model runs as if forward with −β, and Fx and
  the torque change sign on the way back.
* Outputs are the forces of the soil on the wheel in the wheel frame: Fx > 0 drawbar pull
  forward, Fy along +y (it opposes the side slip, so Fy < 0 for β > 0), Fz > 0 upwards (carries
  the load). ``torque_nm`` is the resisting torque about +y the drive motor must supply:
  positive when driving forward, negative when braking forward or driving in reverse.
* SI units throughout, and in the names: ``_m``, ``_rad``, ``_n``, ``_nm``, ``_pa``.

Reference: G. Ishigami, A. Miwa, K. Nagatani, K. Yoshida, "Terramechanics-Based Model for
Steering Maneuver of Planetary Exploration Rovers on Loose Soil", J. Field Robotics 24(3),
233–250, 2007; J. Y. Wong, *Theory of Ground Vehicles*, 4th ed., Wiley, 2008.
"""

from .contact import ContactAngles, ContactModel, WheelForces, contact_angles, wheel_forces
from .kinematics import SlipState, slip_angle_rad, slip_ratio, slip_state, travel_direction
from .soil import (
    DEFAULT_SOIL_NAME,
    SOIL_PRESETS,
    BekkerPressureSinkage,
    ReecePressureSinkage,
    SoilParams,
    soil_preset,
)
from .steady_state import solve_sinkage
from .wheel import WheelParams

__all__ = [
    "DEFAULT_SOIL_NAME",
    "SOIL_PRESETS",
    "BekkerPressureSinkage",
    "ContactAngles",
    "ContactModel",
    "ReecePressureSinkage",
    "SlipState",
    "SoilParams",
    "WheelForces",
    "WheelParams",
    "contact_angles",
    "slip_angle_rad",
    "slip_ratio",
    "slip_state",
    "soil_preset",
    "solve_sinkage",
    "travel_direction",
    "wheel_forces",
]
