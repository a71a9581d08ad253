"""Chapter 5: end-to-end steering models, training, open- and closed-loop evaluation, serving."""
