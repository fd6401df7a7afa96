"""Initial per-view depth: a monocular network (Depth Anything V2) when its weights are present,
else weight-free plane-sweep stereo, aligned in disparity space to the sparse points."""
