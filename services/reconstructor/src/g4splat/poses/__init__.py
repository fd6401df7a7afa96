"""Cameras and sparse points of a job: given poses (SfM for unposed input lands here later),
the choice of training and test views, and points triangulated from known poses."""
