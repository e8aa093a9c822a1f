"""Compositions of stages, and reports read from their files only."""
