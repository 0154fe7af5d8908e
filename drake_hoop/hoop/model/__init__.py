"""The hoop's model: parameters (`params`), rolling and free-fall dynamics with guards and resets
(`dynamics`), the hybrid plant (`plant`) and its simulation (`simulate`).

May import: the shared bottom layers only (``drake_hoop.checks``, ``drake_hoop.hybrid``).
"""

__all__: list[str] = []
