"""Temporal AlexNet with temporal-adaptive convolutions (spec §1.1).

One implementation serves both modes: a clip ``(B, L, C, H, W)`` (training) and
one frame plus the carried descriptor window (tracking). The window of a layer is
the last three global-average descriptors of its input, oldest first, shape
``(B, 3, Cin)``; frame t is calibrated from ``(d[t-2], d[t-1], d[t])`` with indices
clamped at 0, so the scheme is causal.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


class TemporalAdaptiveConv(nn.Module):
    """A 3x3 conv whose kernel is re-calibrated per frame from a temporal window.

    ``W_t = W * (1 + alpha_t)`` scales the *input* channels and ``b_t = b * (1 + beta_t)``
    with a scalar ``beta_t``; ``alpha`` and ``beta`` come from (3,1,1) temporal convs
    over the pooled descriptors. Scaling the input channels of ``x`` by ``1 + alpha``
    is the same linear map as scaling the kernel, and keeps the kernel fixed, so one
    dense conv serves a whole batch of frames instead of a grouped conv with per-frame
    weights.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, window: int = 3):
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.window = window
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, kernel_size, kernel_size))
        self.bias = nn.Parameter(torch.empty(out_channels))
        # names follow the official checkpoint; both start at zero: a plain conv
        self.temporalconv = nn.Conv3d(in_channels, in_channels, (window, 1, 1))
        self.fc = nn.Conv3d(in_channels, 1, (window, 1, 1))
        # official op order (per-frame kernels, grouped conv): bit-identical to the
        # official code, slower; see ``set_exact_numerics``
        self.per_frame_kernel = False
        # an inference kernel ``fast_conv(x, bias, scale)`` for the dense conv with its
        # per-frame bias and input-channel scale (the fast engine's Winograd conv), or None
        self.fast_conv: nn.Module | None = None
        # a per-channel constant added after the per-frame bias: where the fast engine
        # folds the following BatchNorm into this conv (None in training; a buffer, so that
        # it follows .to(device), and never in a checkpoint)
        self.register_buffer("out_shift", None, persistent=False)
        nn.init.kaiming_uniform_(self.weight, a=5 ** 0.5)
        fan_in = in_channels * kernel_size * kernel_size
        nn.init.uniform_(self.bias, -(fan_in ** -0.5), fan_in ** -0.5)
        for m in (self.temporalconv, self.fc):
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)

    def calibration(self, desc: torch.Tensor, window: torch.Tensor | None):
        """Per-frame (alpha, beta) from descriptors ``desc`` (B, L, Cin).

        Returns alpha (B, L, Cin), beta (B, L, 1) and the new window (B, 3, Cin).
        """
        k = self.window
        if window is None:
            prev = desc[:, :1].expand(-1, k - 1, -1)
        else:
            prev = window[:, 1:]
        seq = torch.cat([prev, desc], dim=1).transpose(1, 2)  # (B, Cin, L + k - 1)
        alpha = F.conv1d(seq, self.temporalconv.weight.flatten(2), self.temporalconv.bias)
        beta = F.conv1d(seq, self.fc.weight.flatten(2), self.fc.bias)
        new_window = seq[:, :, -k:].transpose(1, 2)
        return alpha.transpose(1, 2), beta.transpose(1, 2), new_window

    def frame_bias(self, beta: torch.Tensor) -> torch.Tensor:
        """The per-frame bias ``b * (1 + beta_t)`` (plus ``out_shift`` where a BatchNorm
        was folded in), (B*L, Cout) from ``beta`` (B, L, 1)."""
        bias = self.bias * (1.0 + beta.reshape(-1, 1))
        return bias if self.out_shift is None else bias + self.out_shift

    def forward(self, x: torch.Tensor, window: torch.Tensor | None = None):
        """``x`` (B, L, Cin, H, W) → ((B*L, Cout, H', W'), new window (B, 3, Cin))."""
        b, l, c, h, w = x.shape
        desc = x.mean(dim=(-2, -1))
        alpha, beta, new_window = self.calibration(desc, window)
        bias = self.frame_bias(beta)
        if self.fast_conv is not None:
            return self.fast_conv(x.reshape(b * l, c, h, w), bias, (1.0 + alpha).reshape(b * l, c)), new_window
        if self.per_frame_kernel:
            kernel = self.weight.unsqueeze(0) * (1.0 + alpha).reshape(b * l, 1, c, 1, 1)
            out = F.conv2d(x.reshape(1, b * l * c, h, w), kernel.reshape(-1, c, *kernel.shape[-2:]),
                           bias.reshape(-1), groups=b * l)
            return out.reshape(b * l, -1, *out.shape[-2:]), new_window
        xs = (x * (1.0 + alpha)[..., None, None]).reshape(b * l, c, h, w)
        return F.conv2d(xs, self.weight) + bias[:, :, None, None], new_window


class TemporalAlexNet(nn.Module):
    """block1-3 (plain), temporalconv1 + b_f1, temporalconv2 + b_f2. No padding; stride 8."""

    def __init__(self, channels: tuple[int, int, int, int, int] = (96, 256, 384, 384, 256)):
        super().__init__()
        c1, c2, c3, c4, c5 = channels
        self.block1 = nn.Sequential(
            nn.Conv2d(3, c1, kernel_size=11, stride=2), nn.BatchNorm2d(c1),
            nn.MaxPool2d(kernel_size=3, stride=2), nn.ReLU(inplace=True),
        )
        self.block2 = nn.Sequential(
            nn.Conv2d(c1, c2, kernel_size=5), nn.BatchNorm2d(c2),
            nn.MaxPool2d(kernel_size=3, stride=2), nn.ReLU(inplace=True),
        )
        self.block3 = nn.Sequential(nn.Conv2d(c2, c3, kernel_size=3), nn.BatchNorm2d(c3), nn.ReLU(inplace=True))
        self.temporalconv1 = TemporalAdaptiveConv(c3, c4)
        self.b_f1 = nn.Sequential(nn.BatchNorm2d(c4), nn.ReLU(inplace=True))
        self.temporalconv2 = TemporalAdaptiveConv(c4, c5)
        self.b_f2 = nn.BatchNorm2d(c5)
        self.out_channels = c5

    def spatial(self, x: torch.Tensor) -> torch.Tensor:
        """The frame-wise part (block1-3) on (N, 3, H, W)."""
        return self.block3(self.block2(self.block1(x)))

    def temporal(self, f: torch.Tensor, b: int, windows=(None, None)):
        """The temporal part on block3 features ``f`` (B*L, C, H, W), frames batch-major."""
        f = f.reshape(b, -1, *f.shape[1:])
        f, w1 = self.temporalconv1(f, windows[0])
        f = self.b_f1(f)
        f = f.reshape(b, -1, *f.shape[1:])
        f, w2 = self.temporalconv2(f, windows[1])
        return self.b_f2(f), (w1, w2)

    def forward(self, x: torch.Tensor, windows=(None, None)):
        """``x`` (B, L, 3, H, W) → features (B, L, C, h, w) and the windows after frame L-1."""
        b, l = x.shape[:2]
        f = self.spatial(x.reshape(b * l, *x.shape[2:]))
        f, windows = self.temporal(f, b, windows)
        return f.reshape(b, l, *f.shape[1:]), windows
