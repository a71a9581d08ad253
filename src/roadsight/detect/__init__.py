"""Chapter 3: the one-stage multi-scale anchor-based still-image detector."""
