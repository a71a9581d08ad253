"""Side-by-side benchmarks of roadsight against peers measured in the same run."""
