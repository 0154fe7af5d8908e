"""The application layer: the ``drake-hoop`` command line, its hoop and juggler commands, the demo,
the diagram pictures and the one place that writes files (`drake_hoop.app.io`)."""

__all__: list[str] = []
