"""drake-hoop: hybrid optimal control on Drake for the ball in a double hoop and the 1-DOF juggler.

Subpackages: `drake_hoop.hoop` (the double hoop), `drake_hoop.juggler` (the juggler); the shared
record of a hybrid run is `drake_hoop.hybrid.HybridTrajectory`. Importing the package itself
loads neither numpy nor Drake (the command line's ``--help`` needs only the standard library);
``HybridTrajectory`` is imported on first use.
"""

__all__ = ["HybridTrajectory"]
__version__ = "0.1.0"


def __getattr__(name):
    if name == "HybridTrajectory":
        from .hybrid import HybridTrajectory

        return HybridTrajectory
    raise AttributeError(f"module 'drake_hoop' has no attribute {name!r}")
