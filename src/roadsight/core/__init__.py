"""Task-independent foundations: errors, atomic writes, configs, checkpoints, seeding, training loop."""
