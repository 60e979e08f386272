"""Numeric precision of ACT's heavy layers: float32, or bfloat16 autocast where it is fast.

On CPUs with AMX or AVX-512 BF16 (Intel Sapphire Rapids and later, AMD Zen 4 and later)
oneDNN runs bfloat16 convolutions and matrix products several times faster than float32;
on CUDA GPUs with bf16 support (Ampere and later) tensor cores do the same. Autocast
keeps the weights, the optimiser and every reduction that needs range (GroupNorm,
LayerNorm, softmax, the loss) in float32 and runs only the convolutions and linear layers
in bfloat16, so training needs no loss scaling (bf16 has float32's exponent range).

At the paper's configuration (two 240x320 cameras, full ResNet18) bf16 autocast trains
about 1.9x faster on this project's reference CPU; at the CPU recipe's 24x32 images the
matrices are too small for it to pay and it is slower (docs/benchmarks.md). That is why
precision is a setting of each preset (``paper``: ``auto``, ``small``/``cpu``: ``fp32``)
rather than one global switch, and why ``auto`` looks at the hardware instead of assuming.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

#: ``fp32``: everything in float32 (bitwise reproducible on the CPU); ``bf16``: autocast
#: convolutions and linear layers to bfloat16; ``auto``: ``bf16`` where the hardware
#: has fast bfloat16 units, else ``fp32``.
PRECISIONS: tuple[str, ...] = ("fp32", "bf16", "auto")


def fast_bf16(device: torch.device | str) -> bool:
    """Whether ``device`` has native bfloat16 matrix units (not emulation)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        cpu = torch.cpu
        amx = getattr(cpu, "_is_amx_tile_supported", lambda: False)()
        avx512_bf16 = getattr(cpu, "_is_avx512_bf16_supported", lambda: False)()
        return bool(amx or avx512_bf16) and torch.backends.mkldnn.is_available()  # type: ignore[no-untyped-call]
    return False


def resolve_precision(precision: str, device: torch.device | str) -> str:
    """``auto`` -> ``bf16`` or ``fp32`` for this device; other values are checked only."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if precision == "auto":
        return "bf16" if fast_bf16(device) else "fp32"
    return precision


@contextlib.contextmanager
def autocast(device: torch.device | str, precision: str) -> Iterator[None]:
    """Run the enclosed forward pass at ``precision`` (resolved, i.e. ``fp32``/``bf16``)."""
    device = torch.device(device)
    if precision == "auto":
        raise ValueError("resolve 'auto' with resolve_precision() before entering autocast")
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        yield
