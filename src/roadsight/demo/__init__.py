"""The main job: the whole pipeline on the synthetic world, ending in one HTML report."""
