"""Input-sensitive random weights, for tests, benchmarks and parity checks.

N(0, 1/fan_in) kernels, norm weights near 1, BatchNorm statistics near (0, 1): the
outputs depend on the input. Small uniform weights make every output equal and
prove nothing.
"""

from __future__ import annotations

import torch


def input_sensitive_init_(model: torch.nn.Module, seed: int = 0, calib: float = 0.3) -> torch.nn.Module:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("gamma"):
                p.fill_(0.5)  # TIF modulation on
            elif p.dim() > 1:
                # ConvTranspose2d keeps its input channels first
                fan_in = p.shape[0] if "modulation.conv1." in name else p[0].numel()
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
