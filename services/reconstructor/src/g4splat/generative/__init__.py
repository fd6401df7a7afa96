"""The generative loop: new views from inpainting, their depth, planes and colours."""
