"""File formats only (KITTI object, KITTI tracking, Udacity logs): parse, validate, write. numpy, no torch."""
