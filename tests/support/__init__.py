"""Helpers shared by the test modules (motions, captures, poses); fixtures are in ``tests/conftest.py``."""
