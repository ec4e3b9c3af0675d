"""Test-session settings.

One torch thread: the suite's models are tiny, and on a shared 2-core machine two threads per
process measured many times slower than one (the stages run one thread per process too)."""

from __future__ import annotations

import torch

torch.set_num_threads(1)
