"""Official metrics: the KITTI 2D protocol, tracking (TrackEval), steering errors.

numpy only, never torch, so evaluating starts fast.
"""
