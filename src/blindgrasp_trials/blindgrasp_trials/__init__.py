"""Closed-loop trials of the blindgrasp stack: run, record, judge, plot, suites, report."""
