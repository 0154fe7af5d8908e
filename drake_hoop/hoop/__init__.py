"""The ball in a double hoop (paper 000): hybrid plant, simulation, planning and control."""

from .dynamics import RollingBall, RollingBall_
from .params import Hoop, HoopParams, rolling_coefficients
from .plant import OUTPUT_NAMES, HoopPlant, Mode
from .simulate import simulate_hoop

__all__ = [
    "Hoop",
    "HoopParams",
    "HoopPlant",
    "Mode",
    "OUTPUT_NAMES",
    "RollingBall",
    "RollingBall_",
    "rolling_coefficients",
    "simulate_hoop",
]
