"""torch Datasets and samplers on top of formats: detection frames, video clips, steering sequences."""
