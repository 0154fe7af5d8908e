"""Control of the hoop: LQR and TVLQR designs (`lqr`; on the rig's sampled drive `sampled_lqr`;
their cache `design_cache`), the controller systems (`controllers`), the ideal closed loops and
their judges (`loops`), the task objects (`tasks`) and the swing's judge (`swing`).

May import: ``drake_hoop.hoop.model``, ``.planning`` and the shared bottom layers.
"""

__all__: list[str] = []
