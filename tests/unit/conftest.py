"""Fixtures shared by the unit tests of the working arm: the configured machine."""

import pytest

import ehm.config as cfg
from ehm.plant import LoadSensingParams, WorkingArmDynamics
from ehm.plant.arm_dynamics import load_arm

ARM_HYDRAULICS = cfg.CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml"
ARM_MECHANICS = cfg.CONFIG_DIR / "machine" / "wheel_loader_arm.yaml"


@pytest.fixture(scope="module")
def hyd():
    """LoadSensingParams of the configured wheel-loader hydraulics."""
    return cfg.load(LoadSensingParams, ARM_HYDRAULICS, section="hydraulics")


@pytest.fixture(scope="module")
def dyn():
    """WorkingArmDynamics of the configured wheel-loader arm (50 kg payload)."""
    return WorkingArmDynamics(load_arm(ARM_MECHANICS))
