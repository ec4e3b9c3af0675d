"""The sparse voxel backbone: one SparseTensor type and pure-torch conv/attention on it."""

from lato2.sparse.attention import (
    SparseCrossAttention,
    SparseSelfAttention,
    grouped_attention,
    window_partition,
)
from lato2.sparse.conv import (
    SparseDownConv3d,
    SubMConv3d,
    conv3d_weight_to_sparse,
    down_conv3d,
    subm_conv3d,
)
from lato2.sparse.kernel_map import down_map, subm_kernel_map
from lato2.sparse.nn import SparseActivation, SparseLayerNorm, SparseLinear
from lato2.sparse.padded import Padding, from_padded, padding_of, to_padded
from lato2.sparse.pool import downsample_pool, scatter_pool
from lato2.sparse.subdivide import SparseSubdivide, conv_transpose_weight_to_sparse, subdivide
from lato2.sparse.tensor import SparseTensor

__all__ = [
    "Padding",
    "SparseActivation",
    "SparseCrossAttention",
    "SparseDownConv3d",
    "SparseLayerNorm",
    "SparseLinear",
    "SparseSelfAttention",
    "SparseSubdivide",
    "SparseTensor",
    "SubMConv3d",
    "conv3d_weight_to_sparse",
    "conv_transpose_weight_to_sparse",
    "down_conv3d",
    "down_map",
    "from_padded",
    "downsample_pool",
    "grouped_attention",
    "padding_of",
    "scatter_pool",
    "subdivide",
    "subm_conv3d",
    "subm_kernel_map",
    "to_padded",
    "window_partition",
]
