"""File formats only (KITTI object, KITTI tracking, Udacity logs).

Parse, validate with path:line errors, write atomically. numpy only, never torch.
"""
