"""ViewCrafter (Yu et al., TPAMI 2025, arXiv 2409.02048) as an inpainting backend.

A video diffusion model built on DynamiCrafter: a 3D UNet (spatial attention, temporal attention
and temporal convolutions) denoises the VAE latents of a whole camera path at once, conditioned
on the latents of point-cloud renders of that path (holes left black), on a text prompt and on
the CLIP image tokens of the path's first frame (a real photo) through a resampler. Sampling is
DDIM with v-prediction on a zero-terminal-SNR schedule, classifier-free guidance 7.5 rescaled by
0.7.

Modules: `config` (sizes and sampler settings, the published variants), `attention`, `unet`,
`autoencoder`, `clip` (the OpenCLIP ViT-H text and image towers), `resampler`, `schedule`
(betas and the DDIM sampler), `model` (the whole checkpoint as one module tree), `tokenizer`,
`video` (targets ordered along a camera path, in clips), `weights`, `backend`.
"""
