"""The 2DGS trainer with the 2DGS, MAtCha and G4Splat losses (the surfel model itself, its
checkpoints and `TrainView` are in `g4splat.render`, which every stage that renders shares).

Modules: `config` (TrainConfig, light), `init_from_points` (one surfel per point), `ssim`,
`losses` (pure loss functions), `optim` (Adam with the 2DGS learning rates), `densify`
(clone/split/prune, Adam state kept consistent), `initial` (the views and surfels training
starts from), `trainer` (`train_surfels`), `stage`.

This package file imports nothing heavy: `config` is read by the pipeline config tree.
"""
