"""Render tests (a package, so that test_render.py here and tests/cli/test_render.py can
share a basename under pytest's default import mode)."""
