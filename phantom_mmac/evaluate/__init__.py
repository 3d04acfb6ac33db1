"""Scenarios, metrics, figures, reports and the ``evaluate`` command."""
