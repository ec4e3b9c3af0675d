"""Sparse 3D convolutions in pure torch: one code path for CPU and CUDA, any thread count.

Weights are stored as ``[K^3, C_in, C_out]`` (offset-major, x-major offsets), i.e. a
``Conv3d`` weight ``[C_out, C_in, kx, ky, kz]`` permuted; ``conv3d_weight_to_sparse`` converts.
Two algorithms compute the same submanifold conv from the cached kernel map:
``"im2col"`` (default; gather ``[rows, K^3*C]`` in row chunks with a zero row for misses, one
matmul per chunk) and ``"gather_scatter"`` (per offset: gather hit rows, matmul,
``index_add``). im2col is the default because it was the faster one on CPU in
``bench/bench_sparse_conv.py``, which times both (docs/experiments.md); both use one
hand-written backward that stores no gathered copies.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import torch
from torch import Tensor, nn
from torch.autograd.function import once_differentiable

from lato2.sparse.kernel_map import SubmKernelMap, down_map, subm_kernel_map
from lato2.sparse.tensor import SparseTensor

Backend = Literal["torch", "spconv"]
ConvAlgo = Literal["gather_scatter", "im2col"]


def conv3d_weight_to_sparse(weight: Tensor) -> Tensor:
    """``[C_out, C_in, k, k, k]`` (``nn.Conv3d``) -> ``[k^3, C_in, C_out]``."""
    c_out, c_in = weight.shape[:2]
    return weight.permute(2, 3, 4, 1, 0).reshape(-1, c_in, c_out)


IM2COL_CHUNK_ROWS = 16384


def _gather_rows(padded: Tensor, nbr: Tensor) -> Tensor:
    """im2col block ``[rows, K^3 * C]``: ``index_select`` on the flat map, faster on CPU than
    advanced indexing ``padded[nbr]``."""
    rows = padded.index_select(0, nbr.reshape(-1))
    return rows.reshape(nbr.shape[0], nbr.shape[1] * padded.shape[1])


def _conv_fwd(f: Tensor, weight: Tensor, kmap: SubmKernelMap, algo: ConvAlgo) -> Tensor:
    """``out[o] = sum_k f[nbr[o, k]] @ weight[k]`` (misses read a zero row)."""
    kk, c_in, _ = weight.shape
    if algo == "im2col":
        padded = torch.cat([f, f.new_zeros(1, c_in)])
        w = weight.reshape(kk * c_in, -1)
        chunks = [
            _gather_rows(padded, kmap.nbr[s : s + IM2COL_CHUNK_ROWS]) @ w
            for s in range(0, max(len(f), 1), IM2COL_CHUNK_ROWS)
        ]
        return torch.cat(chunks)
    centre = kk // 2
    out = f @ weight[centre]
    for j, (in_rows, out_rows) in enumerate(kmap.pairs):
        if j != centre and in_rows.numel():
            out.index_add_(0, out_rows, (f[in_rows] @ weight[j]).to(out.dtype))
    return out


def _weight_grad(f: Tensor, g: Tensor, kmap: SubmKernelMap, algo: ConvAlgo) -> Tensor:
    """``dW[k] = sum_o f[nbr[o, k]]^T g[o]``, recomputing the gathers instead of storing them."""
    kk, c_in = kmap.nbr.shape[1], f.shape[1]
    if algo == "im2col":
        padded = torch.cat([f, f.new_zeros(1, c_in)])
        gw = f.new_zeros(kk * c_in, g.shape[1])
        for s in range(0, len(f), IM2COL_CHUNK_ROWS):
            cols = _gather_rows(padded, kmap.nbr[s : s + IM2COL_CHUNK_ROWS])
            gw += cols.T @ g[s : s + IM2COL_CHUNK_ROWS]
        return gw.reshape(kk, c_in, -1)
    return torch.stack([f[i].T @ g[o] for i, o in kmap.pairs])


class _SubmConv(torch.autograd.Function):
    """Memory-lean autograd: saves only feats and weight. A submanifold map is symmetric
    (``o = i + d`` iff ``i = o - d``), so the feature gradient is the same conv applied to
    the output gradient with the kernel mirrored and transposed: a gather, no scatter of
    duplicates, hence fast and deterministic."""

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: Any, f: Tensor, weight: Tensor, kmap: SubmKernelMap, algo: ConvAlgo
    ) -> Tensor:
        ctx.save_for_backward(f, weight)
        ctx.kmap, ctx.algo = kmap, algo
        return _conv_fwd(f, weight, kmap, algo)

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, g: Tensor) -> tuple[Tensor | None, Tensor | None, None, None]:
        f, weight = ctx.saved_tensors
        dt = g.dtype  # under autocast the forward ran (and g arrives) in the autocast dtype
        gf = gw = None
        if ctx.needs_input_grad[0]:
            mirrored = weight.to(dt).flip(0).transpose(1, 2)
            gf = _conv_fwd(g, mirrored, ctx.kmap, ctx.algo).to(f.dtype)
        if ctx.needs_input_grad[1]:
            gw = _weight_grad(f.to(dt), g, ctx.kmap, ctx.algo).to(weight.dtype)
        return gf, gw, None, None


def subm_conv3d(
    x: SparseTensor, weight: Tensor, bias: Tensor | None = None, algo: ConvAlgo = "im2col"
) -> SparseTensor:
    """Submanifold conv: output at exactly the input voxels, equal to a dense ``conv3d`` with
    padding K//2 on the zero-filled grid, read at the active voxels."""
    kk, c_in, _ = weight.shape
    k = round(kk ** (1 / 3))
    if k**3 != kk or c_in != x.num_channels:
        raise ValueError(
            f"weight {tuple(weight.shape)} does not fit K^3 x {x.num_channels} x C_out"
        )
    if algo not in ("gather_scatter", "im2col"):
        raise ValueError(f"unknown conv algo {algo!r}; use 'gather_scatter' or 'im2col'")
    out = _SubmConv.apply(x.feats, weight, subm_kernel_map(x, k), algo)
    if bias is not None:
        out = out + bias.to(out.dtype)
    return x.replace(out)


def down_conv3d(x: SparseTensor, weight: Tensor, bias: Tensor | None = None) -> SparseTensor:
    """Kernel-2 stride-2 conv: outputs at ``unique(coords // 2)``, res halves; equal to a dense
    ``conv3d(kernel_size=2, stride=2)`` read at those voxels."""
    if weight.shape[:2] != (8, x.num_channels):
        raise ValueError(f"weight {tuple(weight.shape)} does not fit 8 x {x.num_channels} x C_out")
    m = down_map(x)
    n_out, c_in = m.coords.shape[0], x.num_channels
    blocks = x.feats.new_zeros(n_out, 8, c_in)
    blocks = blocks.index_put((m.parent, m.child), x.feats)
    out = blocks.reshape(n_out, 8 * c_in) @ weight.reshape(8 * c_in, -1)
    if bias is not None:
        out = out + bias.to(out.dtype)
    return SparseTensor(m.coords, out, x.res // 2, x.batch_size, cache=m.cache, check=False)


def init_conv_(weight: Tensor, bias: Tensor | None, fan_in: int) -> None:
    """The default ``nn.Conv3d`` init (kaiming-uniform with a=sqrt(5) => U(+-1/sqrt(fan_in)))."""
    bound = 1.0 / math.sqrt(fan_in)
    with torch.no_grad():
        weight.uniform_(-bound, bound)
        if bias is not None:
            bias.uniform_(-bound, bound)


def _check_backend(backend: str) -> None:
    if backend != "torch":
        raise ValueError(
            f"sparse conv backend {backend!r} is not implemented; only 'torch' is available"
        )


class _SparseConvBase(nn.Module):
    def __init__(
        self, taps: int, in_channels: int, out_channels: int, bias: bool, backend: Backend
    ) -> None:
        super().__init__()
        _check_backend(backend)
        self.in_channels, self.out_channels, self.backend = in_channels, out_channels, backend
        self.weight = nn.Parameter(torch.empty(taps, in_channels, out_channels))
        self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
        init_conv_(self.weight, self.bias, taps * in_channels)

    def extra_repr(self) -> str:
        return (
            f"{self.in_channels}, {self.out_channels}, taps={self.weight.shape[0]}, "
            f"bias={self.bias is not None}, backend={self.backend!r}"
        )


class SubMConv3d(_SparseConvBase):
    """Submanifold K^3 conv (outputs at the input voxels); kernel maps cached on the input."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int = 3,
        bias: bool = True,
        backend: Backend = "torch",
        algo: ConvAlgo = "im2col",
    ) -> None:
        super().__init__(kernel_size**3, in_channels, out_channels, bias, backend)
        self.kernel_size, self.algo = kernel_size, algo

    def forward(self, x: SparseTensor) -> SparseTensor:
        return subm_conv3d(x, self.weight, self.bias, self.algo)


class SparseDownConv3d(_SparseConvBase):
    """Kernel-2 stride-2 conv: res -> res/2, outputs at ``unique(coords // 2)``."""

    def __init__(
        self, in_channels: int, out_channels: int, bias: bool = True, backend: Backend = "torch"
    ) -> None:
        super().__init__(8, in_channels, out_channels, bias, backend)

    def forward(self, x: SparseTensor) -> SparseTensor:
        return down_conv3d(x, self.weight, self.bias)
