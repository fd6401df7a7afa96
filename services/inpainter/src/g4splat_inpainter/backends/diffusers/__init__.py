"""Any diffusers inpainting pipeline folder (SD-2 inpainting, SDXL inpainting, ...), view by view.

Operators have these weights far more often than the multi-view models; each target is
completed alone, so the views agree only through the loop's colour consistency.
"""
