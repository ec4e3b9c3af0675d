"""Which stored meshes the models train on (the paper's "w/o synthetic" ablation)."""

from __future__ import annotations

from lato2.config.base import Section

SYNTHETIC_ID_PREFIX = "synth-"  # ids given by `lato2 synth` (lato2.synth.generate)


class DataConfig(Section):
    use_synthetic: bool = True  # False: train only on meshes whose id is not synth-*
