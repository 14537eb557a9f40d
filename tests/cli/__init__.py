"""Tests of the command line, one module per command group (a package: its module
names, e.g. cli.test_stability, must not clash with tests/models/test_stability.py)."""
