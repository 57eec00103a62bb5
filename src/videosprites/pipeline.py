"""Whole-pipeline runs: ``make`` (every stage with defaults on a user's video) and
``demo`` (the same on the built-in synthetic creature)."""
from __future__ import annotations
