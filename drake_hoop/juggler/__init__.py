"""The 1-DOF juggler of paper 001 (Tian, Koessler, Sanfelice): a ball on a rod bounced by a piston.

Modules: `params` (JugglerParams, Table I), `ballistics` (closed forms of the flow and of kappa_c),
`plant` (JugglerPlant, the hybrid plant (1)-(10) with stops and a resting mode), `reference`
(BouncingReference, H_r).
"""

from .params import JugglerParams, consistent_post_impact_speed
from .plant import JugglerMode, JugglerPlant, impact_map
from .reference import BouncingReference

__all__ = ["JugglerParams", "consistent_post_impact_speed", "JugglerMode", "JugglerPlant",
           "impact_map", "BouncingReference"]
