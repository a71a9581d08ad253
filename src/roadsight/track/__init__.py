"""Online tracking-by-detection: motion model, association, track lifecycle."""
