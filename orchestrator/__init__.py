"""FMI co-simulation master: scenarios, scheduling, network channels, results."""
