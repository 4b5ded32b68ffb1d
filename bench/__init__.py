"""Benchmarks (``make bench``): each module has ``run(quick) -> dict``; results go to bench/results/."""
