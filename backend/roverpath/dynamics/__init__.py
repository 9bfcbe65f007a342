"""Rover dynamics (paper §3, Eq. 6; §5.1 step 4): a 4-wheeled rover driving a path on soil.

Model, in one paragraph (docs/dynamics.md has every equation and number): the chassis is one
rigid body with six degrees of freedom (the wheels' mass lumped in), carrying four wheels each
with a velocity-controlled drive joint (PI on the wheel rate, torque-limited) and a
rate-limited steering servo. At every step each wheel finds the terrain under it (bilinear DEM
height, finite-difference normal), its penetration along the normal (the sinkage), its slip
ratio and slip angle in the local terrain frame, and the terramechanics forces (the compiled
model :func:`roverpath.terramechanics.fast.wheel_forces_kernel`, by default read from a table of
its values, :mod:`roverpath.terramechanics.table`) plus a normal damping term. A
wheel that leaves the ground carries nothing. Gravity, contact forces and the drive torque
reactions move the chassis with a linearly implicit Euler step (contact damping and slip
stiffness implicit), which stays stable at millisecond steps; the wheel rate is implicit in
its own PI loop, which removes the stiff spin mode. A pure-pursuit follower with four-wheel
steering tracks the smoothed candidate at 0.06 m/s; the run ends reached, stuck, rollover,
deviated or timeout. DC-motor models turn the joint torques and rates into electrical power.

Modules: :mod:`.params` (all parameters, packed for the compiled code), :mod:`.reference`
(the readable step, ``step(params, state, control) -> state``), :mod:`.kernel` (the same step
compiled, and the whole run loop), :mod:`.simulate` (placement, :func:`simulate_path`, and
:func:`simulate_batch`: one path driven once per draw of soils and parameters, cheaper per run).

Frames: DEM/world frame x east, y north, z up (metres); body frame x forward, y left, z up,
origin at the centre of mass; wheel terrain frame x along the wheel's heading in the terrain
plane, y left, z the terrain normal. Attitude as Z-Y-X Euler angles: yaw about z, then pitch
about y (positive nose down), then roll about x (positive left side up).
"""

from .params import DynamicsParams
from .simulate import RunResult, simulate_batch, simulate_path

__all__ = ["DynamicsParams", "RunResult", "simulate_batch", "simulate_path"]
