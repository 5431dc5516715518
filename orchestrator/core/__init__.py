"""The master core: scenarios and their resolution, the tick loop (Python and C), channels, observers."""
