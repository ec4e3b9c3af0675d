"""Attention over SparseTensors with ``scaled_dot_product_attention`` and padded batching.

Tokens are grouped (a group = one sample, or one window of one sample) and each query attends
only to the keys of its own group. ``grouped_attention`` pads groups into ``[S, H, L, d]``
batches with a key-padding mask. Groups are bucketed by length: sorted, and a call takes a
group only while it fills ``MIN_FILL`` of the padded slot, since SDPA costs the padded size (a
batch of 2 meshes trains faster on one CPU thread than in one padded call; docs/experiments.md,
"Sparse attention no longer pads a short group to a long one"). A group with many
queries is split into query segments (queries are independent given the keys), and each SDPA
call holds at most ``max_scores`` attention scores. The plan depends only on the group
lengths, so results are deterministic.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lato2.sparse.tensor import SparseTensor, voxel_keys

DEFAULT_MAX_SCORES = 1 << 26
MIN_FILL = 0.8  # a call's segments each fill at least this share of its padded slot


def _ranges(starts: Tensor, lens: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Rows of the concatenated ranges ``[starts[s], starts[s]+lens[s])``, with each row's range
    id and position inside its range."""
    seg = torch.repeat_interleave(torch.arange(len(lens), device=lens.device), lens)
    first = torch.cumsum(lens, 0) - lens
    within = torch.arange(int(lens.sum()), device=lens.device) - first[seg]
    return starts[seg] + within, seg, within


def _plan(
    q_len: Tensor, k_len: Tensor, heads: int, max_scores: int, min_fill: float = MIN_FILL
) -> list[Tensor]:
    """Split groups into query segments and bucket them into SDPA calls.

    Segments go in order of decreasing length, and a call takes the next one only while that
    segment fills at least ``min_fill`` of its padded ``lq x lk`` slot: SDPA costs the padded
    size, so two groups of 1,500 and 300 tokens are cheaper as two calls than as one.

    Returns, per call, an int64 ``[S, 3]`` CPU tensor of (group, query start within the group,
    query count)."""
    k_lens = k_len.tolist()
    segs: list[tuple[int, int, int]] = []
    for g, (nq, nk) in enumerate(zip(q_len.tolist(), k_lens, strict=True)):
        step = max(1, max_scores // (heads * max(nk, 1)))
        segs.extend((g, s, min(step, nq - s)) for s in range(0, nq, step))
    segs.sort(key=lambda t: (-t[2], -k_lens[t[0]], t[0], t[1]))
    calls, cur, lq, lk = [], [], 0, 0
    for seg in segs:
        nk = k_lens[seg[0]]
        new_lk = max(lk, nk)
        full = (len(cur) + 1) * heads * lq * new_lk > max_scores
        sparse = seg[2] * nk < min_fill * lq * new_lk  # it would pad more than it computes
        if cur and (full or sparse):
            calls.append(torch.tensor(cur, dtype=torch.int64))
            cur, new_lk = [], nk
        if not cur:
            lq = seg[2]
        cur.append(seg)
        lk = new_lk
    if cur:
        calls.append(torch.tensor(cur, dtype=torch.int64))
    return calls


def grouped_attention(
    q: Tensor,
    k: Tensor,
    v: Tensor,
    q_offsets: Tensor,
    k_offsets: Tensor,
    max_scores: int = DEFAULT_MAX_SCORES,
) -> Tensor:
    """Per-group SDPA. ``q`` ``[Nq, H, d]``, ``k``/``v`` ``[Nk, H, d]``; group g owns query
    rows ``q_offsets[g]:q_offsets[g+1]`` and key rows ``k_offsets[g]:k_offsets[g+1]``.
    Returns ``[Nq, H, d_v]``. A group with queries but no keys is an error (its softmax would
    be over nothing)."""
    if q_offsets.shape != k_offsets.shape:
        raise ValueError("q_offsets and k_offsets must have one entry per group (+1)")
    q_off, k_off = q_offsets.cpu(), k_offsets.cpu()
    q_len, k_len = q_off.diff(), k_off.diff()
    bad = torch.nonzero((q_len > 0) & (k_len == 0)).flatten()
    if bad.numel():
        raise ValueError(f"groups {bad.tolist()[:8]} have queries but no keys to attend to")
    heads, dev = q.shape[1], q.device
    rows_out, vals_out = [], []
    for call in _plan(q_len, k_len, heads, max_scores):
        g, q_start, nq = call[:, 0], call[:, 1], call[:, 2]
        nk = k_len[g]
        lq, lk = int(nq.max()), int(nk.max())
        q_rows, q_seg, q_pos = (t.to(dev) for t in _ranges(q_off[g] + q_start, nq))
        k_rows, k_seg, k_pos = (t.to(dev) for t in _ranges(k_off[g], nk))
        s = len(call)
        qp = _pad(q, q_rows, q_seg * lq + q_pos, s, lq)
        kp = _pad(k, k_rows, k_seg * lk + k_pos, s, lk)
        vp = _pad(v, k_rows, k_seg * lk + k_pos, s, lk)
        mask = None
        if bool((nk < lk).any()):
            mask = (torch.arange(lk)[None, :] < nk[:, None]).to(dev)[:, None, None, :]
        o = F.scaled_dot_product_attention(qp, kp, vp, attn_mask=mask)
        o = o.transpose(1, 2).reshape(s * lq, heads, -1)
        rows_out.append(q_rows)
        vals_out.append(o[q_seg * lq + q_pos])
    out = q.new_zeros(q.shape[0], heads, v.shape[2])
    if rows_out:
        out = out.index_put((torch.cat(rows_out),), torch.cat(vals_out))
    return out


def _pad(x: Tensor, rows: Tensor, slots: Tensor, s: int, length: int) -> Tensor:
    """Rows of ``x`` [N,H,d] placed at ``slots`` of a zero ``[s, H, length, d]`` batch."""
    flat = x.new_zeros(s * length, x.shape[1], x.shape[2]).index_put((slots,), x[rows])
    return flat.reshape(s, length, x.shape[1], x.shape[2]).transpose(1, 2)


def window_partition(x: SparseTensor, window: int, shift: int = 0) -> tuple[Tensor, Tensor]:
    """Cached grouping of the voxels of ``x`` into non-overlapping ``window``^3 cells, the
    grid shifted by ``shift`` voxels. Returns ``perm`` (rows in window order) and window
    ``offsets`` into ``perm``."""
    if window < 1 or not 0 <= shift < window:
        raise ValueError(f"need window >= 1 and 0 <= shift < window, got {window}, {shift}")

    def build() -> tuple[Tensor, Tensor]:
        c = x.coords.to(torch.int64)
        cells = torch.cat([c[:, :1], (c[:, 1:] + shift) // window], dim=1)
        keys = voxel_keys(cells, (x.res + shift) // window + 1)
        sorted_keys, perm = torch.sort(keys, stable=True)
        _, counts = torch.unique_consecutive(sorted_keys, return_counts=True)
        return perm, torch.cat([counts.new_zeros(1), torch.cumsum(counts, 0)])

    return x.cached(("window", window, shift), build)


def check_heads(dim: int, num_heads: int) -> None:
    """Heads split the channels evenly: a bad width fails at construction, not in a reshape."""
    if dim % num_heads:
        raise ValueError(f"dim {dim} is not divisible by num_heads {num_heads}")


class SparseSelfAttention(nn.Module):
    """Multi-head self-attention within each sample (``window=None``) or within each
    (shifted) window of ``window``^3 voxels of each sample."""

    def __init__(
        self,
        dim: int,
        num_heads: int,
        window: int | None = None,
        shift: int = 0,
        qkv_bias: bool = True,
        max_scores: int = DEFAULT_MAX_SCORES,
    ) -> None:
        super().__init__()
        check_heads(dim, num_heads)
        if window is not None and not 0 <= shift < window:
            raise ValueError(f"need 0 <= shift < window, got shift={shift}, window={window}")
        self.num_heads, self.window, self.shift, self.max_scores = (
            num_heads,
            window,
            shift,
            max_scores,
        )
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: SparseTensor) -> SparseTensor:
        n, c = x.feats.shape
        q, k, v = self.qkv(x.feats).reshape(n, 3, self.num_heads, -1).unbind(1)
        if self.window is None:
            o = grouped_attention(q, k, v, x.layout, x.layout, self.max_scores)
        else:
            perm, off = window_partition(x, self.window, self.shift)
            ow = grouped_attention(q[perm], k[perm], v[perm], off, off, self.max_scores)
            o = ow.new_zeros(ow.shape).index_put((perm,), ow)
        return x.replace(self.proj(o.reshape(n, c)))


class SparseCrossAttention(nn.Module):
    """Each voxel of ``x`` attends to the tokens of its own sample in ``context``: a
    SparseTensor (e.g. the latent) with the same batch size, or a dense ``[B, L, C_ctx]``."""

    def __init__(
        self,
        dim: int,
        num_heads: int,
        context_dim: int | None = None,
        qkv_bias: bool = True,
        max_scores: int = DEFAULT_MAX_SCORES,
    ) -> None:
        super().__init__()
        check_heads(dim, num_heads)
        self.num_heads, self.max_scores = num_heads, max_scores
        self.q = nn.Linear(dim, dim, bias=qkv_bias)
        self.kv = nn.Linear(context_dim or dim, 2 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: SparseTensor, context: SparseTensor | Tensor) -> SparseTensor:
        if isinstance(context, SparseTensor):
            ctx, k_off, b = context.feats, context.layout, context.batch_size
        else:
            if context.ndim != 3:
                raise ValueError(f"dense context must be [B, L, C], got {tuple(context.shape)}")
            b, length = context.shape[:2]
            ctx = context.reshape(b * length, -1)
            k_off = torch.arange(b + 1, device=ctx.device) * length
        if b != x.batch_size:
            raise ValueError(f"context batch size {b} != query batch size {x.batch_size}")
        n, c = x.feats.shape
        q = self.q(x.feats).reshape(n, self.num_heads, -1)
        k, v = self.kv(ctx).reshape(ctx.shape[0], 2, self.num_heads, -1).unbind(1)
        o = grouped_attention(q, k, v, x.layout, k_off, self.max_scores)
        return x.replace(self.proj(o.reshape(n, c)))
