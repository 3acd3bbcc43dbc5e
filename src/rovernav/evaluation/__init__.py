"""Rollouts of any policy, metric definitions and seed aggregation."""
