"""Extraction (§1): background plate, tracking one object, matting, the analysis canvas."""
