"""Actuation layer plants (no ROS import): valve-controlled cylinder, load-sensing circuit, working arm."""

from ehm.plant.arm_dynamics import WorkingArmDynamics
from ehm.plant.arm_plant import ArmPlantState, WorkingArmPlant
from ehm.plant.cylinder import (CylinderPlantParams, CylinderState, CylinderValveParams, EndStopParams,
                                PressureLimitParams, SensorParams, ValveControlledCylinder)
from ehm.plant.force_profile import ForceComponent, ForceProfile
from ehm.plant.load_sensing import (CompensatorParams, LoadSensingCircuit, LoadSensingParams, PumpParams,
                                    SectionParams)
from ehm.plant.valve import SpoolDynamicsParams, effective_opening, flow_gain_from_rating, signed_sqrt

__all__ = [
    "CylinderPlantParams", "CylinderState", "CylinderValveParams", "EndStopParams", "PressureLimitParams",
    "SensorParams", "ValveControlledCylinder", "ForceComponent", "ForceProfile", "SpoolDynamicsParams",
    "effective_opening", "flow_gain_from_rating", "signed_sqrt", "WorkingArmDynamics", "WorkingArmPlant",
    "ArmPlantState", "LoadSensingCircuit", "LoadSensingParams", "PumpParams", "CompensatorParams",
    "SectionParams",
]
