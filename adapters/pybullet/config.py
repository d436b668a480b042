"""The `[world] type = "pybullet"` section: the physics and motion parameters of the simulated cell.

Importing this module never imports pybullet. Every physical constant that calibration tunes lives
here, so a tuned value is recorded with the resolved config of every result it produced.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from adapters.core.config import AdapterConfig

#: [world] overrides under which the arm goes exactly where it is sent (no execution or depth error)
EXACT_ARM = {"execution_error_m": 0.0, "execution_error_rad": 0.0, "depth_error_m": 0.0}


class PybulletWorldConfig(AdapterConfig):
    type: Literal["pybullet"] = "pybullet"
    time_step_s: float = Field(default=1 / 240, gt=0, le=0.01)
    """Physics step; the soft finger springs are stable at 1/240 s."""
    solver_iterations: int = Field(default=10, ge=5, le=200)
    """Constraint solver iterations; with friction anchors 10-20 hold grasps, and 10
    costs half of 20 per step."""
    object_friction: float = Field(default=0.8, gt=0, le=2)
    """Lateral friction of rigid objects (toys carry their own, see the catalogue)."""
    finger_friction: float = Field(default=0.7, gt=0, le=2)
    """Lateral friction of the RG6's rigid pads (hard plastic on the smooth YCB surfaces)."""
    soft_finger_friction: float = Field(default=1.2, gt=0, le=2)
    """Lateral friction of the soft fingers' silicone skin."""
    soft_finger_stiffness: float = Field(default=3000.0, gt=100, le=1e6)
    """Contact stiffness of the soft fingers' skin, N/m: silicone gives under a fingertip landing
    on an object (the rigid pads have rigid contact)."""
    bin_friction: float = Field(default=0.5, gt=0, le=2)
    """Lateral friction of the bins' floor and walls."""
    bin_x_m: float = Field(default=0.60, ge=0.2, le=1.2)
    """The pick bin's inner floor along x (the image's width)."""
    bin_y_m: float = Field(default=0.70, ge=0.2, le=0.75)
    """... and along y (the image's height; a D435 at 1 m sees about 0.78 m of it). 0.60 x 0.70 m is
    the paper's white pick bin (docs/calibration.md, "The frozen world")."""
    bin_wall_m: float = Field(default=0.05, gt=0.02, le=0.3)
    """Height of the bins' walls: "a shallow bin" (DeepClawBenchmark records no depth; 5 cm is this
    project's reading). Higher walls put the open fingers on the rim beside a ball that rolled there."""
    drop_x_m: float | None = Field(default=None, gt=0.05, le=1.2)
    """Where a new pile is dropped and picked objects are put back, centred in the bin: x side ..."""
    drop_y_m: float | None = Field(default=None, gt=0.05, le=0.75)
    """... and y side (the paper's code put objects back within 0.345 x 0.45 m); default, either
    unset: the bin less 6 cm (a pile) or 7 cm (a put-back) at each wall."""
    collision_force_n: float = Field(default=150.0, gt=0, le=500)
    """Vertical force on the tool during the descent that stops it: the emergency stop (150 N is
    the UR5's default protective-stop force limit)."""
    execution_error_m: float = Field(default=0.02, ge=0, le=0.05)
    """Standard deviation of the tool's position error at the grasp, per axis: the eye-to-hand
    calibration of a camera 1 m away, the blob centre's offset from the object's and the arm, which
    the paper names as what rigid-on-rigid grasps suffer from; drawn from the scene seed, recorded in
    truth. The one world parameter fitted to the paper's heuristic rows (docs/calibration.md: 1 cm
    gave rg6 76% on Level-1 against the paper's 54%, 2 cm gives 56%)."""
    execution_error_rad: float = Field(default=0.08, ge=0, le=0.5)
    """Standard deviation of the tool's yaw error at the grasp."""
    depth_error_m: float = Field(default=0.01, ge=0, le=0.05)
    """Standard deviation of the grasp height's error: the depth the camera reads at the grasp point
    (a D435 at 1 m is off by about 1 % of the distance) and the arm's error along z. A rigid pinch
    placed too high on a ball squeezes it out; soft fingers curl over it."""
    insertion_m: float = Field(default=0.05, ge=0, le=0.15)
    """How far below the seen top surface the fingertips descend (floored just above the bin floor):
    most of the authors' soft-finger grasps went as deep as their rule allowed, below a ball's equator."""
    floor_clearance_m: float = Field(default=0.008, ge=0.001, le=0.05)
    """Fingertips stop this far above the bin floor."""
    tool_speed_m_s: float = Field(default=0.25, gt=0, le=1.5)
    """Tool speed limit (UR5-like; the paper's cell moved at about 0.2 m/s)."""
    tool_accel_m_s2: float = Field(default=1.2, gt=0, le=5)
    """Tool acceleration limit (the UR5's default for linear moves is 1.2 m/s^2)."""
    descent_speed_m_s: float = Field(default=0.2, gt=0, le=0.5)
    """Speed of the guarded descent (the stepped part of the approach)."""
    push_speed_m_s: float = Field(default=0.05, gt=0, le=0.25)
    """Speed of the straight push with the closed fingers (stepped through physics): the real cell's
    guarded-move speed (`[world.arm] push_speed_m_s`, its descent speed, at which the force guard
    read every RTDE cycle stops the arm within a few mm); VPG (Zeng et al. 2018) ran its 10 cm pushes
    at a tenth of its arm's joint speed, a few cm/s at the tool."""
    push_force_limit_n: float = Field(default=40.0, gt=0, le=500)
    """Horizontal contact force on the tool during the push that stops it (the push is force-limited,
    not the emergency stop): the real cell's `[world.arm] force_guard_n` (40 N), which its guarded
    moves, the push's included, stop at, far below the UR5's 150 N protective stop; sliding a 1 kg
    object at friction 0.8 takes 8 N, a bin wall passes it within a step or two."""
    press_force_n: float = Field(default=15.0, gt=0, le=100)
    """Upward force on the closed fingertips at which a press push's descent stops on the object's top
    (a press and drag, PushTarget.press): a light touch, a tenth of the 150 N collision stop, under
    the force that dents a soda can from above (several tens of N) or crushes a soft toy, and the
    force at which the drag prototype (benchmarks/push_rule.py's drag rows) moved an apple, a can and a
    sugar box 8-13 cm out of a corner by friction; the real cell's `[world.arm] press_force_n`."""
    press_depth_m: float = Field(default=0.003, ge=0, le=0.02)
    """How much lower than where the press force was felt the fingertips then travel: enough for the
    soft skin and the object to stay loaded against the floor through the drag (3 mm at the skin's
    3 kN/m adds about 9 N), little enough not to crush it; the prototype's value."""
    lift_m: float = Field(default=0.10, gt=0, le=0.5)
    """Lift above the grasp before the (closed-form) return home (the paper lifts 0.1 m)."""
    stepped_lift_m: float = Field(default=0.05, gt=0, le=0.5)
    """How much of the lift is stepped through physics (the acceleration, the pull out of the pile);
    the rest is free space, timed in closed form."""
    hold_s: float = Field(default=0.25, ge=0, le=3)
    """Stepped hold after the lift: what is badly held slips out here."""
    grip_dwell_s: float = Field(default=1.0, ge=0, le=5)
    """Time the gripper waits after its fingers stall before it reports (counted in t_e, not stepped:
    nothing moves then)."""
    home_height_m: float = Field(default=0.45, gt=0.2, le=1.0)
    """Height of the fingertips at the home pose above the table."""
    drop_height_m: float = Field(default=0.12, gt=0, le=0.6)
    """Height above the bin floor from which a new pile is dropped (plus the stack of those below)."""
    settle_s: float = Field(default=1.2, gt=0, le=10)
    """Longest simulated time a dropped pile is given to come to rest."""
    verify_px: int = Field(default=128, ge=32, le=512)
    """Side of the verify frame (a camera under the home pose looking up at the fingers)."""
    verify_view_m: float = Field(default=0.12, gt=0.05, le=0.5)
    """Side of the region the verify frame covers at the fingertips' height."""
    renderer: Literal["tiny", "egl"] = "tiny"
    """TinyRenderer (CPU, always there) or the EGL plugin (software Mesa without a GPU)."""
    shadows: bool = False
    """Shadows in the rendered frame (slower; off as the D435's diffuse light has almost none)."""
