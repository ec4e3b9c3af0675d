"""FLOP counting that sees attention on CPU.

`torch.utils.flop_counter.FlopCounterMode` has formulas for the CUDA attention kernels only.
On CPU, ``F.scaled_dot_product_attention`` dispatches to
``aten._scaled_dot_product_flash_attention_for_cpu``, which it counts as 0 FLOPs, so a
transformer's count silently drops its attention: for the T-Flow at 4,000 vertices, more than
half of the work. `flop_counter` adds torch's own SDPA formulas for that kernel (and its
backward) through ``custom_mapping``, a per-counter table, so no global registry is changed.
"""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode, sdpa_backward_flop_count, sdpa_flop_count

_aten = torch.ops.aten


def _cpu_sdpa(query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def _cpu_sdpa_backward(
    grad_out_shape, query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs
) -> int:
    return sdpa_backward_flop_count(grad_out_shape, query_shape, key_shape, value_shape)


CPU_ATTENTION_FLOPS = {
    _aten._scaled_dot_product_flash_attention_for_cpu: _cpu_sdpa,
    _aten._scaled_dot_product_flash_attention_for_cpu_backward: _cpu_sdpa_backward,
}


def flop_counter() -> FlopCounterMode:
    """A silent `FlopCounterMode` that also counts CPU attention (use as a context manager;
    ``.get_total_flops()`` afterwards)."""
    return FlopCounterMode(display=False, custom_mapping=CPU_ATTENTION_FLOPS)
