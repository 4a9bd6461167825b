"""Readers and writers of users' files: point clouds (clouds) and the LiCamPose datasets'
layouts (licampose, licampose_export)."""
