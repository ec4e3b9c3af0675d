"""The shared rectified-flow core: objective, times, Euler sampler (+ inpainting), guidance,
and a tiny 2-D flow that learns."""

from __future__ import annotations

import math

import pytest
import torch
from torch import Tensor, nn

from lato2.flow import (
    Inpaint,
    cfg_combine,
    expand_time,
    flow_loss,
    generator_for,
    guided,
    interpolate,
    logit_normal,
    noise_like,
    rescale,
    sample,
    sample_times,
    time_grid,
    trajectory,
    uniform,
    velocity_target,
)
from lato2.utils.threads import torch_threads


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _data_velocity(z0: Tensor):
    """The exact velocity of the paths ending at the single point z0: with
    z_t = (1 - t) z0 + t eps, v = eps - z0 = (z_t - z0) / t."""
    return lambda z, t: (z - z0) / t


# --- objective ---------------------------------------------------------------------------


def test_interpolation_endpoints_and_target() -> None:
    g = _gen()
    z, eps = torch.randn(4, 3, generator=g), torch.randn(4, 3, generator=g)
    assert torch.equal(interpolate(z, eps, 0.0), z)
    assert torch.equal(interpolate(z, eps, 1.0), eps)
    assert torch.equal(interpolate(z, eps, torch.zeros(4)), z)
    assert torch.equal(interpolate(z, eps, torch.ones(4)), eps)
    assert torch.allclose(interpolate(z, eps, 0.25), 0.75 * z + 0.25 * eps)
    assert torch.equal(velocity_target(z, eps), eps - z)
    # the target is the time derivative of the path
    h = 1e-3
    fd = (interpolate(z, eps, 0.5 + h) - interpolate(z, eps, 0.5 - h)) / (2 * h)
    assert torch.allclose(fd, velocity_target(z, eps), atol=1e-3)


def test_varlen_batch_index_equals_the_dense_version() -> None:
    g = _gen(1)
    sizes, c = [3, 5, 2], 4
    b, lmax = len(sizes), max(sizes)
    dense_z = torch.randn(b, lmax, c, generator=g)
    dense_eps = torch.randn(b, lmax, c, generator=g)
    valid = torch.arange(lmax)[None, :] < torch.tensor(sizes)[:, None]  # [B, L]
    t = torch.tensor([0.1, 0.6, 0.9])
    flat_z, flat_eps = dense_z[valid], dense_eps[valid]  # [N, C], rows sample-major
    batch = torch.repeat_interleave(torch.arange(b), torch.tensor(sizes))
    flat = interpolate(flat_z, flat_eps, t, batch)
    dense = interpolate(dense_z, dense_eps, t)
    assert torch.equal(flat, dense[valid])
    # each row used its own sample's t
    assert torch.allclose(flat[3], (1 - 0.6) * flat_z[3] + 0.6 * flat_eps[3])
    # the loss over valid tokens agrees between the two layouts
    pred = torch.randn(b, lmax, c, generator=g)
    target = velocity_target(dense_z, dense_eps)
    dense_loss = flow_loss(pred, target, valid)
    flat_loss = flow_loss(pred[valid], target[valid])
    assert torch.allclose(dense_loss, flat_loss)
    # padded tokens do not count: garbage there leaves the loss unchanged
    pred2 = torch.where(valid[..., None], pred, torch.full_like(pred, 1e6))
    assert torch.allclose(flow_loss(pred2, target, valid), dense_loss)
    with pytest.raises(ValueError, match="batch="):
        expand_time(t, flat_z)  # [B] times for [N] rows needs the index


def test_flow_loss_is_a_per_token_mean() -> None:
    # two samples: one token with error 2 per channel, three tokens with error 0
    pred = torch.tensor([[2.0, 2.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    target = torch.zeros(4, 2)
    assert flow_loss(pred, target).item() == pytest.approx(4.0 / 4)  # not (4 + 0) / 2
    w = torch.tensor([1.0, 0.0, 0.0, 1.0])
    assert flow_loss(pred, target, w).item() == pytest.approx(2.0)
    empty = flow_loss(pred, target, torch.zeros(4, dtype=torch.bool))
    assert empty.item() == 0.0 and not torch.isnan(empty)


# --- times -------------------------------------------------------------------------------


def test_rescale_identity_monotone_endpoints() -> None:
    t = torch.linspace(0, 1, 101, dtype=torch.float64)
    assert torch.equal(rescale(t, 1.0), t)
    for s in (0.5, 3.0):
        r = rescale(t, s)
        assert r[0].item() == 0.0 and r[-1].item() == 1.0
        assert bool((r[1:] > r[:-1]).all())
    assert rescale(0.5, 3.0) == pytest.approx(0.75)
    assert bool((rescale(t[1:-1], 3.0) > t[1:-1]).all())  # s > 1 leans toward noise
    grid = time_grid(4, 3.0)
    assert grid.tolist() == pytest.approx([1.0, 0.9, 0.75, 0.5, 0.0])


def test_logit_normal_range_median_and_uniform() -> None:
    t = logit_normal(20000, mean=1.0, std=1.0, generator=_gen(2))
    assert bool(((t > 0) & (t < 1)).all())
    assert t.median().item() == pytest.approx(1 / (1 + math.exp(-1.0)), abs=0.01)
    logit = torch.log(t / (1 - t))
    assert logit.std().item() == pytest.approx(1.0, abs=0.03)
    t0 = logit_normal(20000, mean=0.0, std=0.5, generator=_gen(2))
    assert t0.median().item() == pytest.approx(0.5, abs=0.01)
    u = uniform(20000, generator=_gen(3))
    assert bool(((u >= 0) & (u < 1)).all())
    assert u.mean().item() == pytest.approx(0.5, abs=0.01)
    assert torch.equal(sample_times(5, "uniform", generator=_gen(3)), uniform(5, _gen(3)))
    with pytest.raises(ValueError, match="unknown time distribution"):
        sample_times(5, "beta")  # type: ignore[arg-type]


def test_determinism_under_a_fixed_generator() -> None:
    assert torch.equal(logit_normal(64, generator=_gen(5)), logit_normal(64, generator=_gen(5)))
    assert not torch.equal(logit_normal(64, generator=_gen(5)), logit_normal(64, generator=_gen(6)))
    a = noise_like((7, 3), generator_for(1, "mesh-a"))
    assert torch.equal(a, noise_like((7, 3), generator_for(1, "mesh-a")))
    assert not torch.equal(a, noise_like((7, 3), generator_for(1, "mesh-b")))
    like = torch.zeros(7, 3, dtype=torch.float64)
    b = noise_like(like, generator_for(1, "mesh-a"))
    assert b.dtype == torch.float64 and b.shape == like.shape
    # the global RNG path draws too (and respects torch.manual_seed)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        x = uniform(8)
        torch.manual_seed(0)
        assert torch.equal(x, uniform(8))
    # the sampler adds no randomness of its own
    noise = noise_like((5, 2), _gen(8))

    def fn(z: Tensor, t: Tensor) -> Tensor:
        return torch.sin(z) + t

    assert torch.equal(sample(fn, noise, 10, 2.0), sample(fn, noise.clone(), 10, 2.0))


# --- sampler -----------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [1, 2, 7, 24])
@pytest.mark.parametrize("s", [1.0, 3.0])
def test_euler_lands_on_the_data_point_for_any_steps(steps: int, s: float) -> None:
    # the straight path is exactly integrated by Euler, whatever the grid
    z0 = torch.randn(6, 4, generator=_gen(9), dtype=torch.float64)
    noise = noise_like((6, 4), _gen(10), dtype=torch.float64)
    out = sample(_data_velocity(z0), noise, steps, rescale=s)
    assert torch.allclose(out, z0, atol=1e-12, rtol=0)
    traj = trajectory(_data_velocity(z0), noise, steps, rescale=s)
    assert len(traj) == steps + 1 and torch.equal(traj[0], noise)
    assert torch.allclose(traj[-1], out)
    # every intermediate state lies on the straight path at its grid time
    for z, t in zip(traj, time_grid(steps, s).tolist(), strict=True):
        assert torch.allclose(z, interpolate(z0, noise, t), atol=1e-12)


def test_euler_converges_on_a_two_point_mixture() -> None:
    # data: +a or -a with probability 1/2; the optimal velocity is (z_t - E[z0 | z_t]) / t,
    # where the posterior weights are N(z_t; (1 - t) x_i, t^2 I)
    a = torch.tensor([1.5, -0.5], dtype=torch.float64)
    points = torch.stack([a, -a])  # [2, D]

    def velocity(z: Tensor, t: Tensor) -> Tensor:
        d2 = ((z[:, None, :] - (1 - t) * points[None]) ** 2).sum(-1)  # [N, 2]
        w = torch.softmax(-d2 / (2 * t**2), dim=1)
        return (z - w @ points) / t

    noise = noise_like((4000, 2), _gen(11), dtype=torch.float64)
    out = sample(velocity, noise, 100)
    dist = torch.cdist(out, points).min(dim=1).values
    assert dist.max().item() < 0.05  # every sample ends on a data point
    frac = (torch.cdist(out, points).argmin(dim=1) == 0).double().mean().item()
    assert 0.45 < frac < 0.55  # and the two modes get their share
    coarse = sample(velocity, noise, 4)
    assert torch.cdist(coarse, points).min(dim=1).values.mean() > dist.mean()


def test_inpaint_holds_the_known_entries() -> None:
    g = _gen(12)
    target = torch.randn(8, 3, generator=g, dtype=torch.float64)
    known = torch.randn(8, 3, generator=g, dtype=torch.float64) + 10.0
    mask = torch.zeros(8, dtype=torch.bool)
    mask[[1, 4, 5]] = True
    noise = noise_like((8, 3), _gen(13), dtype=torch.float64)
    seen: list[tuple[Tensor, Tensor]] = []

    def velocity(z: Tensor, t: Tensor) -> Tensor:
        seen.append((z.clone(), t.clone()))
        return (z - target) / t

    out = sample(velocity, noise, 6, inpaint=Inpaint(known, mask))
    assert torch.equal(out[mask], known[mask])  # exactly the known data at t=0
    assert torch.allclose(out[~mask], target[~mask], atol=1e-12)  # the rest is sampled
    # at every step the model saw the known entries re-noised to that step's t
    for z, t in seen:
        assert torch.allclose(z[mask], ((1 - t) * known + t * noise)[mask], atol=1e-12)
    # a fixed custom noise is used instead of the sampler's when given
    other = noise_like((8, 3), _gen(14), dtype=torch.float64)
    seen.clear()
    sample(velocity, noise, 3, inpaint=Inpaint(known, mask, other))
    z, t = seen[1]
    assert torch.allclose(z[mask], ((1 - t) * known + t * other)[mask], atol=1e-12)
    # a channel mask [N, C] holds single channels
    cmask = torch.zeros(8, 3, dtype=torch.bool)
    cmask[0, 2] = True
    out = sample(velocity, noise, 3, inpaint=Inpaint(known, cmask))
    assert out[0, 2] == known[0, 2] and torch.allclose(out[0, :2], target[0, :2], atol=1e-12)


# --- guidance ----------------------------------------------------------------------------


def test_cfg_w0_is_exactly_cond_and_skips_uncond() -> None:
    calls: list[str] = []

    def model(z: Tensor, t: Tensor, c: str) -> Tensor:
        calls.append(c)
        return z * 2.0 + 1.0 if c == "cond" else torch.full_like(z, float("nan"))

    z, t = torch.randn(5, 3, generator=_gen(15)), torch.tensor(0.5)
    v = guided(model, "cond", "uncond", 0.0)(z, t)
    assert calls == ["cond"]
    assert torch.equal(v, z * 2.0 + 1.0)
    calls.clear()
    v3 = guided(model, "cond", "uncond", 3.0)(z, t)
    assert sorted(calls) == ["cond", "uncond"] and torch.isnan(v3).all()

    vc, vu = torch.randn(4, generator=_gen(16)), torch.randn(4, generator=_gen(17))
    assert torch.equal(cfg_combine(vc, vu, 0.0), vc)
    assert torch.allclose(cfg_combine(vc, vu, 3.0), 4 * vc - 3 * vu)
    assert torch.allclose(cfg_combine(vc, vu, -1.0), vu)  # w = -1 is the unconditional model


# --- it learns ---------------------------------------------------------------------------


def test_a_tiny_flow_loss_goes_down_and_samples_match_the_data_mean() -> None:
    mean = torch.tensor([1.5, -1.0])
    centres = torch.tensor([[0.5, 0.0], [-0.5, 0.0]])  # two blobs around `mean`
    g = _gen(18)

    def data(n: int) -> Tensor:
        pick = torch.randint(0, 2, (n,), generator=g)
        return mean + centres[pick] + 0.1 * torch.randn(n, 2, generator=g)

    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = nn.Sequential(nn.Linear(3, 64), nn.SiLU(), nn.Linear(64, 64), nn.SiLU())
        net.append(nn.Linear(64, 2))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    with torch_threads(1):  # a tiny net: more threads only contend on a shared CPU
        for _ in range(300):
            z = data(256)
            eps = noise_like(z, g)
            t = logit_normal(256, generator=g)
            pred = net(torch.cat([interpolate(z, eps, t), t[:, None]], dim=1))
            loss = flow_loss(pred, velocity_target(z, eps))
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
    first, last = sum(losses[:30]) / 30, sum(losses[-30:]) / 30
    assert last < 0.6 * first

    with torch.no_grad():
        noise = noise_like((2000, 2), g)
        out = sample(lambda z, t: net(torch.cat([z, t.expand(len(z), 1)], 1)), noise, 20)
    assert (noise.mean(0) - mean).norm() > 1.5  # the noise starts far from the data mean
    assert (out.mean(0) - mean).norm() < 0.15
    std = out.std(0)
    assert bool((std < 0.6).all())  # contracted from the unit noise toward the data
    assert std[0] > 1.5 * std[1]  # and spread along x, where the two blobs lie
