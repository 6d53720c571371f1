"""Small builders shared by the tests."""

from __future__ import annotations

import torch

from tdatrack.config import ModelConfig
from tdatrack.models.init import input_sensitive_init_
from tdatrack.models.network import TCTrackNet


def fanin_init_(model: torch.nn.Module, seed: int = 0, calib: float = 0.3) -> torch.nn.Module:
    """Input-sensitive random weights (see tdatrack.models.init)."""
    return input_sensitive_init_(model, seed, calib)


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
