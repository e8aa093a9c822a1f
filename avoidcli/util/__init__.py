"""Helpers below everything else: atomic files, run paths, plots, provenance."""
