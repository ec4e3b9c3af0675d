"""Sparse convs against dense torch conv3d on the same zero-filled grid."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lato2.sparse import (
    SparseDownConv3d,
    SparseSubdivide,
    SparseTensor,
    SubMConv3d,
    conv3d_weight_to_sparse,
    conv_transpose_weight_to_sparse,
    down_conv3d,
    subm_conv3d,
    subm_kernel_map,
)
from lato2.sparse.testing import random_sparse

ALGOS = ["gather_scatter", "im2col"]


def _at(dense: torch.Tensor, st: SparseTensor) -> torch.Tensor:
    """Dense [B,C,R,R,R] read at the voxels of ``st`` -> [N,C]."""
    c = st.coords.long()
    return dense[c[:, 0], :, c[:, 1], c[:, 2], c[:, 3]]


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("kernel_size", [3, 5])
def test_subm_conv_matches_dense_forward_and_grads(algo: str, kernel_size: int) -> None:
    x = random_sparse([60, 45], res=8, channels=3, seed=1, dtype=torch.float64)
    w = torch.randn(5, 3, kernel_size, kernel_size, kernel_size, dtype=torch.float64)
    b = torch.randn(5, dtype=torch.float64)
    feats = x.feats.clone().requires_grad_(True)
    w_sp = conv3d_weight_to_sparse(w).detach().requires_grad_(True)
    b_sp = b.clone().requires_grad_(True)
    out = subm_conv3d(x.replace(feats), w_sp, b_sp, algo=algo)

    dense_in = x.to_dense().requires_grad_(True)
    w_d, b_d = w.clone().requires_grad_(True), b.clone().requires_grad_(True)
    ref = _at(F.conv3d(dense_in, w_d, b_d, padding=kernel_size // 2), x)
    torch.testing.assert_close(out.feats, ref)

    g = torch.randn_like(ref)
    (out.feats * g).sum().backward()
    (ref * g).sum().backward()
    torch.testing.assert_close(feats.grad, _at(dense_in.grad, x))
    torch.testing.assert_close(w_sp.grad, conv3d_weight_to_sparse(w_d.grad))
    torch.testing.assert_close(b_sp.grad, b_d.grad)


def test_subm_conv_gradcheck() -> None:
    x = random_sparse([7, 5], res=3, channels=2, seed=2, dtype=torch.float64)
    f = x.feats.clone().requires_grad_(True)
    w = torch.randn(27, 2, 3, dtype=torch.float64, requires_grad=True)
    for algo in ALGOS:
        assert torch.autograd.gradcheck(
            lambda f, w, a=algo: subm_conv3d(x.replace(f), w, algo=a).feats, (f, w)
        )


def test_down_conv_matches_dense_forward_and_grads() -> None:
    x = random_sparse([80, 30, 55], res=8, channels=4, seed=3, dtype=torch.float64)
    w = torch.randn(6, 4, 2, 2, 2, dtype=torch.float64)
    feats = x.feats.clone().requires_grad_(True)
    w_sp = conv3d_weight_to_sparse(w).detach().requires_grad_(True)
    out = down_conv3d(x.replace(feats), w_sp)
    assert out.res == 4 and out.batch_size == 3

    expect = torch.unique(torch.cat([x.coords[:, :1], x.coords[:, 1:] // 2], 1), dim=0)
    assert torch.equal(torch.unique(out.coords, dim=0), expect)
    assert out.num_voxels == expect.shape[0]

    dense_in = x.to_dense().requires_grad_(True)
    w_d = w.clone().requires_grad_(True)
    ref = _at(F.conv3d(dense_in, w_d, stride=2), out)
    torch.testing.assert_close(out.feats, ref)
    g = torch.randn_like(ref)
    (out.feats * g).sum().backward()
    (ref * g).sum().backward()
    torch.testing.assert_close(feats.grad, _at(dense_in.grad, x))
    torch.testing.assert_close(w_sp.grad, conv3d_weight_to_sparse(w_d.grad))


def test_learned_subdivide_is_transposed_conv() -> None:
    x = random_sparse([20, 9], res=4, channels=3, seed=4, dtype=torch.float64)
    up = SparseSubdivide(3, 5).double()
    out = up(x)
    assert out.res == 8 and out.num_voxels == 8 * x.num_voxels
    w_t = torch.randn(3, 5, 2, 2, 2, dtype=torch.float64)
    with torch.no_grad():
        up.weight.copy_(conv_transpose_weight_to_sparse(w_t))
    out = up(x)
    ref = _at(F.conv_transpose3d(x.to_dense(), w_t, up.bias, stride=2), out)
    torch.testing.assert_close(out.feats, ref)


def test_row_permutation_equivariance() -> None:
    x = random_sparse([70, 50], res=6, channels=4, seed=5)
    conv = SubMConv3d(4, 6)
    g = torch.Generator().manual_seed(0)
    # permute within each sample, keeping rows contiguous per batch element
    perm = torch.cat([torch.randperm(70, generator=g), 70 + torch.randperm(50, generator=g)])
    xp = SparseTensor(x.coords[perm], x.feats[perm], x.res)
    for algo in ALGOS:
        conv.algo = algo
        torch.testing.assert_close(conv(xp).feats, conv(x).feats[perm], rtol=1e-5, atol=1e-6)
    down = SparseDownConv3d(4, 3)
    a, b = down(x), down(xp)
    assert torch.equal(a.coords, b.coords)  # outputs come out sorted by voxel key
    torch.testing.assert_close(a.feats, b.feats, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("algo", ALGOS)
def test_same_bits_with_one_or_two_threads(algo: str) -> None:
    x = random_sparse([2000, 1500], res=16, channels=32, seed=6)
    conv, down = SubMConv3d(32, 32, algo=algo), SparseDownConv3d(32, 32)
    old = torch.get_num_threads()
    results = []
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            f = x.feats.clone().requires_grad_(True)
            out = down(conv(x.replace(f)))
            out.feats.square().sum().backward()
            results.append((out.feats.detach(), f.grad))
    finally:
        torch.set_num_threads(old)
    assert torch.equal(results[0][0], results[1][0])
    assert torch.equal(results[0][1], results[1][1])


def test_kernel_map_cached_and_shared_by_replace() -> None:
    x = random_sparse([30], res=5, channels=2, seed=7)
    conv1, conv2 = SubMConv3d(2, 4), SubMConv3d(4, 4)
    y = conv2(conv1(x))
    assert y.cache is x.cache and torch.equal(y.coords, x.coords)
    kmap = subm_kernel_map(x)
    assert subm_kernel_map(y) is kmap
    # every pair really is a neighbour at its offset
    for k, (i, o) in enumerate(kmap.pairs):
        d = x.coords[i, 1:] - x.coords[o, 1:]
        off = torch.tensor([k // 9 - 1, (k // 3) % 3 - 1, k % 3 - 1])
        assert torch.equal(d, off.expand_as(d))
        assert torch.equal(x.coords[i, 0], x.coords[o, 0])


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="backend 'spconv' is not implemented"):
        SubMConv3d(2, 2, backend="spconv")
    x = random_sparse([10], res=4, channels=2)
    with pytest.raises(ValueError, match="does not fit"):
        subm_conv3d(x, torch.randn(27, 3, 2))
    with pytest.raises(ValueError, match="unknown conv algo"):
        subm_conv3d(x, torch.randn(27, 2, 2), algo="fft")
    dup = SparseTensor(torch.tensor([[0, 1, 1, 1], [0, 1, 1, 1]]), torch.zeros(2, 2), 4)
    with pytest.raises(ValueError, match="duplicate voxels"):
        subm_conv3d(dup, torch.randn(27, 2, 2))
    odd = random_sparse([10], res=5, channels=2)
    with pytest.raises(ValueError, match="even res"):
        down_conv3d(odd, torch.randn(8, 2, 2))


@pytest.mark.parametrize("algo", ALGOS)
def test_bf16_autocast_forward_and_backward(algo: str) -> None:
    x = random_sparse([200, 100], res=8, channels=8, seed=8)
    conv = SubMConv3d(8, 8, algo=algo)
    f = x.feats.clone().requires_grad_(True)
    ref = conv(x.replace(f)).feats
    ref.square().sum().backward()
    ref_fgrad, ref_wgrad = f.grad.clone(), conv.weight.grad.clone()
    f.grad, conv.weight.grad = None, None
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = conv(x.replace(f)).feats
    assert out.dtype == torch.bfloat16
    out.float().square().sum().backward()
    assert f.grad.dtype == torch.float32 and conv.weight.grad.dtype == torch.float32
    torch.testing.assert_close(out.float(), ref, rtol=0.05, atol=0.05)
    torch.testing.assert_close(f.grad, ref_fgrad, rtol=0.1, atol=0.1)
    torch.testing.assert_close(conv.weight.grad, ref_wgrad, rtol=0.1, atol=0.5)


def test_empty_tensor() -> None:
    x = SparseTensor(torch.zeros(0, 4, dtype=torch.long), torch.zeros(0, 3), res=4, batch_size=2)
    for algo in ALGOS:
        f = x.feats.clone().requires_grad_(True)
        y = SubMConv3d(3, 5, algo=algo)(x.replace(f))
        assert y.feats.shape == (0, 5)
        y.feats.sum().backward()
        assert f.grad.shape == (0, 3)
    assert down_conv3d(x, torch.randn(8, 3, 2)).feats.shape == (0, 2)
