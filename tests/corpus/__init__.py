"""The corpus of fixed inputs that shows a restructuring moved nothing (see :mod:`.tool`)."""
