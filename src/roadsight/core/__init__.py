"""Task-independent foundations.

Errors, atomic writes, configs, checkpoints, seeding, the shared training loop.
"""
