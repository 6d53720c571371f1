"""Small builders shared by the tests."""

from __future__ import annotations

import torch

from tdatrack.config import ModelConfig
from tdatrack.models.network import TCTrackNet


def fanin_init_(model: torch.nn.Module, seed: int = 0, calib: float = 0.3) -> torch.nn.Module:
    """Input-sensitive random weights: N(0, 1/fan_in) kernels, norms near 1, BN stats near (0, 1).

    Small uniform weights make every output equal and prove nothing.
    """
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("gamma"):
                p.fill_(0.5)
            elif p.dim() > 1:
                fan_in = p[0].numel() if "conv1.0" not in name or "modulation" not in name else p.shape[0]
                scale = fan_in ** -0.5 * (calib if (".temporalconv." in name or ".fc." in name) else 1.0)
                p.copy_(torch.randn(p.shape, generator=g) * scale)
            elif name.endswith("bias"):
                p.copy_(0.1 * torch.randn(p.shape, generator=g))
            else:
                p.copy_(1 + 0.1 * torch.randn(p.shape, generator=g))
        for name, b in model.named_buffers():
            if name.endswith("running_mean"):
                b.copy_(0.1 * torch.randn(b.shape, generator=g))
            elif name.endswith("running_var"):
                b.copy_(torch.rand(b.shape, generator=g) + 0.5)
    return model


def tiny_config(**kw) -> ModelConfig:
    """A narrow network with small crops so tests run fast on 2 cores."""
    base = dict(exemplar_size=95, instance_size=159, channels=(16, 24, 32, 32, 24), d_model=24, nhead=2,
                dim_feedforward=48, tif_hidden=4, head_convs=2, dropout=0.0)
    base.update(kw)
    return ModelConfig(**base)


def random_net(cfg: ModelConfig | None = None, seed: int = 0) -> TCTrackNet:
    return fanin_init_(TCTrackNet(cfg or tiny_config()), seed).eval()


def dark_images(n: int, size: int, seed: int = 0, level: float = 8.0, batch: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand((batch, n, 3, size, size), generator=g) * level
