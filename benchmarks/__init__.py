"""Benchmarks: one ``bench_<stage>.py`` per stage; ``python -m benchmarks`` runs them."""
