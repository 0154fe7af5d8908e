"""The app layer: the ``drake-hoop`` command line, the demo page, the diagram pictures and the
output files. Only this layer parses arguments, prints progress or writes files."""

__all__: list[str] = []
