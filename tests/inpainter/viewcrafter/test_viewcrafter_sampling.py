"""The schedule, DDIM and guidance pieces of ViewCrafter against their definitions."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from g4splat_inpainter.backends.viewcrafter.config import ScheduleConfig  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.schedule import (  # noqa: E402
    ddim_plan,
    ddim_step,
    guided_v,
    schedule_buffers,
    trailing_timesteps,
)


def test_zero_terminal_snr_schedule():
    buffers = schedule_buffers(ScheduleConfig())
    acp = buffers["alphas_cumprod"].double()
    assert float(acp[-1]) == 0.0
    assert float(acp[0]) == pytest.approx(1 - 0.00085, abs=1e-7)
    assert bool((acp[1:] < acp[:-1]).all())
    assert buffers["scale_arr"].shape == (1400,)
    assert float(buffers["scale_arr"][0]) == 1.0 and float(buffers["scale_arr"][399]) == pytest.approx(0.3)


def test_trailing_timesteps_start_at_the_last_step():
    ts = trailing_timesteps(50)
    assert ts[-1] == 999 and ts[0] == 19 and len(ts) == 50 and (np.diff(ts) == 20).all()
    assert list(trailing_timesteps(4)) == [249, 499, 749, 999]
    with pytest.raises(ValueError):
        trailing_timesteps(0)


def test_guidance_rescale_matches_the_conditional_spread():
    g = torch.Generator().manual_seed(0)
    cond, uncond = torch.randn(2, 4, 3, 5, 5, generator=g), torch.randn(2, 4, 3, 5, 5, generator=g)
    plain = guided_v(cond, uncond, 7.5, 0.0)
    assert torch.allclose(plain, uncond + 7.5 * (cond - uncond))
    full = guided_v(cond, uncond, 7.5, 1.0)
    assert torch.allclose(full.flatten(1).std(dim=1), cond.flatten(1).std(dim=1), rtol=1e-5)
    assert torch.allclose(guided_v(cond, uncond, 7.5, 0.7), 0.7 * full + 0.3 * plain, atol=1e-5)


def test_a_deterministic_ddim_step_with_the_true_v_lands_on_the_clean_latent():
    """With v = a eps - s x0 (the definition), eta 0 and no rescale, the step's x0 prediction is
    exact, so stepping from x_t gives a x0 + s eps at the previous timestep."""
    buffers = schedule_buffers(ScheduleConfig())
    buffers.pop("scale_arr")
    plan = ddim_plan(buffers, 10, eta=0.0)
    g = torch.Generator().manual_seed(1)
    x0, eps = torch.randn(1, 4, 2, 3, 3, generator=g), torch.randn(1, 4, 2, 3, 3, generator=g)
    index = 5
    a, s = plan.sqrt_alphas[index], plan.sqrt_one_minus_alphas[index]
    x_t = a * x0 + s * eps
    v = a * eps - s * x0
    out = ddim_step(x_t, v, plan, index, noise=None)
    prev = plan.alphas_prev[index]
    assert torch.allclose(out, prev.sqrt() * x0 + (1 - prev).sqrt() * eps, atol=1e-5)


def test_a_stochastic_step_needs_noise():
    plan = ddim_plan(schedule_buffers(ScheduleConfig()), 5, eta=1.0)
    x = torch.zeros(1, 4, 1, 2, 2)
    with pytest.raises(ValueError, match="needs noise"):
        ddim_step(x, x, plan, 2, noise=None)
    # The first trailing step (t = 999, alpha 0) has no direction term and finite output.
    out = ddim_step(torch.ones_like(x), torch.ones_like(x), plan, plan.steps - 1, noise=torch.zeros_like(x))
    assert torch.isfinite(out).all()
