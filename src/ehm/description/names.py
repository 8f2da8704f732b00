"""Names of the machine's frames and joints in its URDF, /joint_states and /tf (no imports, no ROS).

The revolute joints are named after the cylinders that drive them: cylinder ``boom`` drives
``boom_joint`` (boom vs machine frame), ``arm`` drives ``arm_joint`` (arm vs boom), ``tilt`` drives
``tilt_joint`` (tool vs arm). A FollowJointTrajectory goal in joint space uses these names; one in
cylinder space uses the cylinder names (:data:`ehm.kinematics.ARM_CYLINDER_NAMES`).
"""

#: The machine frame: x forward, z up, origin on the ground below the front axle (the tipping line).
BASE_FRAME = "base_link"
#: Revolute joints of the working arm, in cylinder order (boom, arm, tilt).
ARM_JOINT_NAMES: tuple[str, str, str] = ("boom_joint", "arm_joint", "tilt_joint")
#: Links moved by those joints, in the same order.
ARM_LINK_NAMES: tuple[str, str, str] = ("boom", "arm", "tool")
#: The tool reference point T (the tool pose of ehm.kinematics), a frame fixed on the tool.
TOOL_TIP_FRAME = "tool_tip"
#: The payload point mass, a frame fixed on the tool.
PAYLOAD_FRAME = "payload"


def cylinder_joint(cylinder: str) -> str:
    """The prismatic joint of a cylinder's rod (value = rod extension x [m])."""
    return f"{cylinder}_cylinder"


def cylinder_swing_joint(cylinder: str) -> str:
    """The passive pin joint about which a cylinder's barrel swings on its parent body [rad]."""
    return f"{cylinder}_cylinder_swing"


def cylinder_links(cylinder: str) -> tuple[str, str]:
    """(barrel link, rod link) of a cylinder."""
    return f"{cylinder}_cylinder_barrel", f"{cylinder}_cylinder_rod"
