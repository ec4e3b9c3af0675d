"""The `train-vvae` and `eval-vvae` stages (the model itself is `lato2.models.vvae`)."""

from lato2.vvae.evaluate import METRIC_KEYS, evaluate_meshes
from lato2.vvae.stage import eval_vvae, train_vvae

__all__ = ["METRIC_KEYS", "eval_vvae", "evaluate_meshes", "train_vvae"]
