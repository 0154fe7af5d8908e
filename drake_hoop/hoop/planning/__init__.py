"""Planning on the hoop: the rolling-task OCP on `DirectCollocation` (`ocp`) with its guard
between the knots (`guards`), the task plans (`plans`: `plan_loop`, `plan_swing`, `plan_throw`)
and the throw's release and landing (`throw`).

May import: ``drake_hoop.hoop.model`` and the shared bottom layers.
"""

__all__: list[str] = []
