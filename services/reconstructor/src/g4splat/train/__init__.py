"""2DGS surfel model and its trainer with the 2DGS, MAtCha and G4Splat losses.

Modules: `config` (TrainConfig, light), `surfel_model` (parameters and activations),
`init_from_points` (one surfel per point), `ssim`, `losses` (pure loss functions),
`optim` (Adam with the 2DGS learning rates), `densify` (clone/split/prune, Adam state kept
consistent), `views` (TrainView), `checkpoint`, `trainer` (`train_surfels`).

This package file imports nothing heavy: `config` is read by the pipeline config tree.
"""
