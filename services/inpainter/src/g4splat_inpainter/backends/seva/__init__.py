"""Stable Virtual Camera (SEVA; Zhou et al., 2025): the network, its sampler and the backend.

Written in this project from the paper and the published architecture; module names load the
published `model.safetensors` strictly. The weights are Stability AI's, under the Stability AI
Non-Commercial License (outputs too): see `weights.py` for the folder layout.
"""
