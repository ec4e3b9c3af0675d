"""The rectified-flow core shared by the V-Flow and the T-Flow: objective, training times,
seeded noise, the Euler sampler (with inpainting) and classifier-free guidance.

Time runs from t=0 (data) to t=1 (noise): ``z_t = (1 - t) z + t eps``, target ``eps - z``.
"""

from lato2.flow.guidance import cfg_combine, guided
from lato2.flow.noise import generator_for, noise_like
from lato2.flow.objective import expand_time, flow_loss, interpolate, velocity_target
from lato2.flow.sampler import (
    Inpaint,
    VelocityFn,
    euler_steps,
    sample,
    time_grid,
    trajectory,
)
from lato2.flow.timesteps import TimeDistribution, logit_normal, rescale, sample_times, uniform

__all__ = [
    "Inpaint",
    "TimeDistribution",
    "VelocityFn",
    "cfg_combine",
    "euler_steps",
    "expand_time",
    "flow_loss",
    "generator_for",
    "guided",
    "interpolate",
    "logit_normal",
    "noise_like",
    "rescale",
    "sample",
    "sample_times",
    "time_grid",
    "trajectory",
    "uniform",
    "velocity_target",
]
