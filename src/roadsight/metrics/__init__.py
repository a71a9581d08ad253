"""Official metrics: the KITTI 2D protocol, tracking (TrackEval), steering errors. numpy, no torch."""
