"""See3D (Ma et al., CVPR 2025, "You See it, You Got it"), the multi-view inpainter G4Splat uses.

A Stable-Diffusion-2.1-shaped UNet whose self-attention runs across all the frames of a request,
conditioned per frame on a "visual condition" (the render to complete, noised) and a mask. Its
published weights (`MVD_weights`, Apache-2.0) load strictly into the modules written here.
"""
