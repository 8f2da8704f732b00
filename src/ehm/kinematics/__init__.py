"""Working-arm geometry and kinematics: cylinder positions <-> joint angles <-> tool pose (no ROS)."""

from ehm.kinematics.arm import FAR_TARGET_FACTOR, LIMIT_TOLERANCE, ArmKinematics, IKResult, ToolPose
from ehm.kinematics.geometry import (
    ARM_CYLINDER_NAMES,
    ArmCylinders,
    ArmDescription,
    ArmGeometry,
    ArmInertia,
    ArmMounts,
    CylinderGeometry,
    CylinderMount,
    CylinderTriangle,
    LinkSection,
    MachineBody,
    load_arm,
)

__all__ = [
    "ARM_CYLINDER_NAMES", "ArmCylinders", "ArmDescription", "ArmGeometry", "ArmInertia", "ArmKinematics",
    "ArmMounts", "CylinderGeometry", "CylinderMount", "CylinderTriangle", "FAR_TARGET_FACTOR", "IKResult",
    "LIMIT_TOLERANCE", "LinkSection", "MachineBody", "ToolPose", "load_arm",
]
