"""Pieces every agent shares: configs, networks, replay with HER, checkpoints, driver."""
