"""The front end: the command line, loading and running a scenario, sweeps."""
