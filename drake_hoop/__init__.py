"""drake-hoop: hybrid optimal control on Drake for the ball in a double hoop and the 1-DOF juggler.

Subpackages: `drake_hoop.hoop` (the double hoop), `drake_hoop.juggler` (the juggler); the shared
record of a hybrid run is `drake_hoop.hybrid.HybridTrajectory`.
"""

from .hybrid import HybridTrajectory

__all__ = ["HybridTrajectory"]
__version__ = "0.1.0"
