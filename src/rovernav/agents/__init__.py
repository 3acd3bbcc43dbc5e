"""Learning agents, one file per algorithm family; shared pieces in ``common``."""
