"""torch Datasets and samplers on top of formats.

Detection frames, video clips, steering sequences (N sequences x M frames).
"""
