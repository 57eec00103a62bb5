"""Rendering: sprites composited on a background, to video files."""
