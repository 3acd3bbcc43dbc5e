"""Paper studies and the demo, as configs plus a runner."""
