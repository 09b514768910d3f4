"""Closed-loop force-tracking evaluation in simulation: scenarios, rollouts, metrics, reports."""
