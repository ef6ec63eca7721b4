"""Thin command-line entry points; the only place that prints."""
