"""The live race, without a web framework: sessions and their plans, the wire protocol, clocks and
the step timer, message budgets and input health (``app/live/README.md``)."""
