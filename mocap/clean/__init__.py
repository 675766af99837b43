"""Cleaning a capture before fitting (filled in below)."""
