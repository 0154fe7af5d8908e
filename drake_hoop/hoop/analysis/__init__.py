"""Analysis of the hoop: regions of attraction certified by SOS (`regions`), their sampled
validation and the Task 1 funnel (`falsification`), their figures (`region_figures`), system
identification (`sysid`) and the figures of runs (`figures`).

May import: every other part of ``drake_hoop.hoop`` and the shared bottom layers; nothing in the
hoop imports it but the package's ``__init__``.
"""

__all__: list[str] = []
