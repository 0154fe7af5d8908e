"""Gymnasium environments of the double hoop and the juggler, and their baseline policies.

Importing this package registers (by entry-point strings, so nothing heavy loads until
`gymnasium.make`):

- ``drake_hoop/HoopLoop-v0``: Task 1, the loop-the-loop (`drake_hoop.envs.hoop.HoopEnv`);
- ``drake_hoop/HoopThrow-v0``: Task 2, the throw onto the inner hoop;
- ``drake_hoop/Juggler-v0``: the 1-DOF juggler (`drake_hoop.envs.juggler.JugglerEnv`).

``gymnasium.make("drake_hoop/HoopLoop-v0", observation="rig")`` picks the observation mode (see
the classes). `baseline_policy` gives each task's own controller as a policy, `random_policy` a
random one. Needs the ``envs`` extra (Gymnasium >= 1.0). See docs/envs.md.
"""

from __future__ import annotations

import gymnasium

__all__ = ["ENV_IDS", "baseline_policy", "random_policy", "HoopEnv", "JugglerEnv"]

#: The registered environment ids and their entry points and fixed keyword arguments.
ENV_IDS = {
    "drake_hoop/HoopLoop-v0": ("drake_hoop.envs.hoop:HoopEnv", {"task": "loop"}),
    "drake_hoop/HoopThrow-v0": ("drake_hoop.envs.hoop:HoopEnv", {"task": "throw"}),
    "drake_hoop/Juggler-v0": ("drake_hoop.envs.juggler:JugglerEnv", {}),
}

for _env_id, (_entry_point, _kwargs) in ENV_IDS.items():
    if _env_id not in gymnasium.registry:
        gymnasium.register(id=_env_id, entry_point=_entry_point, kwargs=_kwargs,
                           disable_env_checker=False)


def __getattr__(name):
    # The environment classes and the policies (`drake_hoop.envs.baselines`) load Drake and the
    # models: only when asked for.
    if name in ("baseline_policy", "random_policy"):
        from . import baselines

        return getattr(baselines, name)
    if name == "HoopEnv":
        from .hoop import HoopEnv

        return HoopEnv
    if name == "JugglerEnv":
        from .juggler import JugglerEnv

        return JugglerEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
