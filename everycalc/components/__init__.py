"""The component library: small acausal models, each a few equations over its ports."""
from .base import Bounds, Component, OnePort, Param, Port, TwoFlange
from .external import ExternalForce, ExternalTorque
from .electrical import (Battery, CurrentLimitedController, Ground, LimitedController, MotorController,
                         SmartLimitedController, SmartSupplyLimitedController, StatorSupplyLimitedController,
                         SupplyLimitedController)
from .motor import DCMotor
from .subsystem import Subsystem
from .friction import Friction, RotaryFriction
from .rotational import (ArmGravity, ConstantTorque, FrictionClamp, FrictionClampBetweenBodies, Gearbox, Inertia,
                         LossyGearbox)
from .rotational import TurningLossyGearbox   # noqa: F401  (a study's, not a file's type: not in __all__)
from .slip import SlipLatchClamp, SlipLatchClampBetweenBodies
from .translational import ConstantForce, Mass, Spring, Wheel

__all__ = [
    "Component", "OnePort", "Param", "Port", "TwoFlange", "Subsystem", "Bounds",
    "Battery", "CurrentLimitedController", "Ground", "MotorController", "DCMotor",
    "LimitedController", "SupplyLimitedController", "StatorSupplyLimitedController",
    "SmartLimitedController", "SmartSupplyLimitedController",
    "ArmGravity", "ConstantTorque", "FrictionClamp", "FrictionClampBetweenBodies", "Gearbox", "Inertia",
    "LossyGearbox", "Friction", "RotaryFriction", "SlipLatchClamp", "SlipLatchClampBetweenBodies",
    "ConstantForce", "Mass", "Spring", "Wheel",
    "ExternalForce", "ExternalTorque",
]
