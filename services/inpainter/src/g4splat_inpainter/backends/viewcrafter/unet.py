"""The 3D (video) UNet of DynamiCrafter/ViewCrafter.

A Stable-Diffusion-shaped UNet run on every frame (frames folded into the batch), with three
temporal parts: a temporal convolution block after every residual block, a temporal transformer
after every spatial transformer, and one temporal transformer after the input convolution.
Time and frame-stride ("fps") embeddings are summed. Parameter names follow the reference's
`lvdm/modules/networks/openaimodel3d.py` (the misspelt `temopral_conv` included), so the
published checkpoints load strictly.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from g4splat_inpainter.backends.see3d.unet import Downsample, Upsample
from g4splat_inpainter.backends.viewcrafter.attention import SpatialTransformer, TemporalTransformer
from g4splat_inpainter.backends.viewcrafter.config import TEXT_TOKENS, UNetConfig

# The reference splits the image tokens per frame when there are exactly 16 per frame (a
# constant in its code, not derived from the resampler), as the 16-frame model's 256 tokens are.
PER_FRAME_IMAGE_TOKENS = 16


def timestep_embedding(timesteps: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding, cosines first: [N] -> [N, dim] (float32)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=timesteps.device) / half)
    args = timesteps[:, None].float() * freqs[None]
    embedding = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        embedding = F.pad(embedding, (0, 1))
    return embedding


class GroupNorm32(nn.GroupNorm):
    """GroupNorm computed in float32 (stable under float16), cast back."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.float()).type(x.dtype)


class TemporalConvBlock(nn.Module):
    """Four (3, 1, 1) convolutions along time with a residual connection."""

    def __init__(self, channels: int) -> None:
        super().__init__()

        def conv(dropout: bool) -> nn.Sequential:
            layers: list[nn.Module] = [nn.GroupNorm(32, channels), nn.SiLU()]
            if dropout:
                layers.append(nn.Dropout(0.0))
            layers.append(nn.Conv3d(channels, channels, (3, 1, 1), padding=(1, 0, 0)))
            return nn.Sequential(*layers)

        self.conv1 = conv(dropout=False)
        self.conv2 = conv(dropout=True)
        self.conv3 = conv(dropout=True)
        self.conv4 = conv(dropout=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C, T, H, W]."""
        return x + self.conv4(self.conv3(self.conv2(self.conv1(x))))


class ResBlock(nn.Module):
    """Residual block with the time embedding added after the first convolution, then the
    temporal convolutions over the frames of each clip."""

    def __init__(self, channels: int, emb_channels: int, out_channels: int) -> None:
        super().__init__()
        self.in_layers = nn.Sequential(GroupNorm32(32, channels), nn.SiLU(), nn.Conv2d(channels, out_channels, 3, padding=1))
        self.emb_layers = nn.Sequential(nn.SiLU(), nn.Linear(emb_channels, out_channels))
        self.out_layers = nn.Sequential(
            GroupNorm32(32, out_channels), nn.SiLU(), nn.Dropout(0.0), nn.Conv2d(out_channels, out_channels, 3, padding=1)
        )
        self.skip_connection = nn.Identity() if out_channels == channels else nn.Conv2d(channels, out_channels, 1)
        self.temopral_conv = TemporalConvBlock(out_channels)

    def forward(self, x: torch.Tensor, emb: torch.Tensor, clips: int) -> torch.Tensor:
        """x: [B*T, C, H, W]; emb: [B*T, E]; clips: B."""
        h = self.in_layers(x)
        h = h + self.emb_layers(emb).type(h.dtype)[..., None, None]
        h = self.skip_connection(x) + self.out_layers(h)
        return _per_clip(self.temopral_conv, h, clips)


def _per_clip(layer: nn.Module, x: torch.Tensor, clips: int) -> torch.Tensor:
    """Apply a [B, C, T, H, W] layer to frames folded as [B*T, C, H, W]."""
    n, c, h, w = x.shape
    video = x.reshape(clips, n // clips, c, h, w).transpose(1, 2)
    return layer(video).transpose(1, 2).reshape(n, c, h, w)


class LayerStack(nn.ModuleList):
    """The layers of one UNet block, each called with what it takes."""

    def forward(self, x: torch.Tensor, emb: torch.Tensor, context: torch.Tensor, clips: int) -> torch.Tensor:
        for layer in self:
            if isinstance(layer, ResBlock):
                x = layer(x, emb, clips)
            elif isinstance(layer, SpatialTransformer):
                x = layer(x, context)
            elif isinstance(layer, TemporalTransformer):
                x = _per_clip(layer, x, clips)
            else:
                x = layer(x)
        return x


class VideoUNet(nn.Module):
    """Predicts v for every frame of a clip of latents.

    Input: the noisy latents concatenated with the latents of the conditioning video.
    """

    def __init__(self, config: UNetConfig) -> None:
        super().__init__()
        self.config = config
        mc = config.model_channels
        emb_dim = mc * 4
        heads_of = lambda ch: (ch // config.num_head_channels, config.num_head_channels)  # noqa: E731

        self.time_embed = nn.Sequential(nn.Linear(mc, emb_dim), nn.SiLU(), nn.Linear(emb_dim, emb_dim))
        self.fps_embedding = nn.Sequential(nn.Linear(mc, emb_dim), nn.SiLU(), nn.Linear(emb_dim, emb_dim))

        def attention_layers(ch: int) -> list[nn.Module]:
            heads, dim_head = heads_of(ch)
            return [
                SpatialTransformer(ch, heads, dim_head, config.transformer_depth, config.context_dim),
                TemporalTransformer(ch, heads, dim_head, config.transformer_depth, use_linear=True),
            ]

        self.input_blocks = nn.ModuleList([LayerStack([nn.Conv2d(config.in_channels, mc, 3, padding=1)])])
        self.init_attn = LayerStack(
            [TemporalTransformer(mc, config.init_attn_heads, config.num_head_channels, config.transformer_depth, use_linear=False)]
        )
        skips = [mc]
        ch = mc
        ds = 1
        for level, mult in enumerate(config.channel_mult):
            for _ in range(config.num_res_blocks):
                layers: list[nn.Module] = [ResBlock(ch, emb_dim, mult * mc)]
                ch = mult * mc
                if ds in config.attention_resolutions:
                    layers += attention_layers(ch)
                self.input_blocks.append(LayerStack(layers))
                skips.append(ch)
            if level != len(config.channel_mult) - 1:
                self.input_blocks.append(LayerStack([Downsample(ch)]))
                skips.append(ch)
                ds *= 2

        self.middle_block = LayerStack([ResBlock(ch, emb_dim, ch), *attention_layers(ch), ResBlock(ch, emb_dim, ch)])

        self.output_blocks = nn.ModuleList()
        for level, mult in reversed(list(enumerate(config.channel_mult))):
            for index in range(config.num_res_blocks + 1):
                layers = [ResBlock(ch + skips.pop(), emb_dim, mult * mc)]
                ch = mult * mc
                if ds in config.attention_resolutions:
                    layers += attention_layers(ch)
                if level and index == config.num_res_blocks:
                    layers.append(Upsample(ch))
                    ds //= 2
                self.output_blocks.append(LayerStack(layers))

        self.out = nn.Sequential(GroupNorm32(32, ch), nn.SiLU(), nn.Conv2d(mc, config.out_channels, 3, padding=1))

    def forward(
        self, x: torch.Tensor, timesteps: torch.Tensor, context: torch.Tensor, fs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """One denoising evaluation.

        Args:
            x: [B, in_channels, T, h, w] noisy latents and conditioning latents.
            timesteps: [B] diffusion steps (0..999).
            context: [B, 77 + N, context_dim] text tokens then image tokens. When N is 16 T
                the image tokens are split per frame (the 16-frame model); otherwise every
                frame sees all of them.
            fs: [B] frame stride (default `config.default_fs`).
        Returns:
            [B, out_channels, T, h, w].
        """
        b, _, t, h, w = x.shape
        dtype = self.time_embed[0].weight.dtype
        emb = self.time_embed(timestep_embedding(timesteps, self.config.model_channels).to(dtype))
        if fs is None:
            fs = torch.full((b,), self.config.default_fs, dtype=torch.long, device=x.device)
        emb = emb + self.fps_embedding(timestep_embedding(fs, self.config.model_channels).to(dtype))
        emb = emb.repeat_interleave(t, dim=0)
        context = self._per_frame_context(context.to(dtype), t)

        hidden = x.to(dtype).transpose(1, 2).reshape(b * t, -1, h, w)
        skips = []
        for index, block in enumerate(self.input_blocks):
            hidden = block(hidden, emb, context, b)
            if index == 0:
                hidden = self.init_attn(hidden, emb, context, b)
            skips.append(hidden)
        hidden = self.middle_block(hidden, emb, context, b)
        for block in self.output_blocks:
            hidden = block(torch.cat([hidden, skips.pop()], dim=1), emb, context, b)
        out = self.out(hidden)
        return out.reshape(b, t, -1, h, w).transpose(1, 2).to(x.dtype)

    @staticmethod
    def _per_frame_context(context: torch.Tensor, frames: int) -> torch.Tensor:
        """[B, 77 + N, D] -> [B*T, 77 + N', D]: the context of each frame."""
        b, length, d = context.shape
        image_tokens = length - TEXT_TOKENS
        if image_tokens == PER_FRAME_IMAGE_TOKENS * frames:
            text = context[:, :TEXT_TOKENS].repeat_interleave(frames, dim=0)
            image = context[:, TEXT_TOKENS:].reshape(b * frames, image_tokens // frames, d)
            return torch.cat([text, image], dim=1)
        return context.repeat_interleave(frames, dim=0)
