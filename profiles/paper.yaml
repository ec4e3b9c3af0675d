# Paper profile (LATO.2 Implementation Details): laid over params.yaml with
#   lato2 params apply-profile profiles/paper.yaml
# 819,200 points per mesh, 1024^3 fine grid, 64^3 latent, the paper's widths; 8xH100.
sample:
  num_points: 819200
  normalize_vdf: true  # the release's unit displacements
  meshes_per_shard: 16
  workers: 16
grid:
  fine_res: 1024
  latent_res: 64
ingest:
  workers: 32
  max_vertices: 100000
synth:
  count: 100000
  workers: 32
# V-VAE: width 512, 8 heads, 32 latent channels (paper); depths and channels are ours, chosen
# to give ~317M trainable parameters (latent skip included) against the paper's ~320M
# (tests/test_config.py).
vvae:
  vdf_downsample: true  # the paper's encoder (off at the CPU scale, see params.yaml)
  vertex_pool: false  # needs a raw VDF; the paper's encoder learns it from unit vectors
  sketch_readout: false
  sketch_tree: false
  decoder_points: false  # ours: the paper's decoder reads only the latent
  kl_weight: 1.0e-06
  point_width: 128
  enc_base_channels: 64
  enc_max_channels: 512
  enc_blocks: 3
  width: 512
  heads: 8
  enc_depth: 24
  dec_depth: 24
  attention: window
  window: 8
  latent_channels: 32
  dec_base_channels: 64
  dec_max_channels: 512
  dec_blocks: 3
  cross_heads: 8
  train:
    lr: 1.0e-4
# T-VAE: 1024 bins, Fourier width 768, d_z 16 (paper); width/heads/decoder depth are ours,
# giving ~178.5M trainable parameters against the paper's ~180M.
tvae:
  bins: 1024
  fourier_width: 768
  width: 1024
  heads: 16
  enc_depth: 8
  dec_depth: 6
  latent_dim: 16
  edge_hidden: 256
  edge_coord_scale: 0.0  # the paper's head: decoder states only, MLP only
  edge_rank: 0
  pair_mode: all  # the paper's decoding (the CPU default scores kNN candidates)
  offset_sketch: false  # ours, not the paper's: the paper's encoder learns the code
  train:
    lr: 1.0e-4
# T-Flow: the paper gives no sizes; width/heads/depth follow TRELLIS's large flow
# transformer, d_z = 16 is the paper's T-VAE latent, c_g a 64^3 occupancy to 16^3 tokens.
tflow:
  # the paper's velocity output; the CPU default's sketch parametrisation needs the T-VAE's
  # offset sketch, which this profile turns off (train-tflow refused the profile without this)
  parametrisation: velocity
  face_weak_prob: null  # the T-VAE's own edge probabilities reach face recovery
  bins: 1024
  fourier_width: 768
  width: 1024
  heads: 16
  depth: 24
  latent_dim: 16
  qk_norm: true
  cg: true
  cg_res: 64
  cg_channels: 128
  cg_tokens_res: 16
  train:
    lr: 1.0e-4
# V-Flow: 12 blocks (the paper) at TRELLIS's sparse-flow width 1024 / 16 heads, on the 32-channel
# latent at 64^3; the condition is 8,192 points in 512 farthest-point tokens (the paper's
# condition is image tokens: the point-cloud encoder sizes are ours).
vflow:
  width: 1024
  heads: 16
  depth: 12
  latent_channels: 32
  latent_res: 64
  pos_width: 192
  fourier_width: 192
  cond_points: 8192
  cond_tokens: 512
  cond_group: 32
  cond_width: 256
  train:
    lr: 1.0e-4
# Vertex count through the V-Flow's count embedding c_vn alone, as in the paper (the CPU
# default also ranks the V-VAE's voxels, `generate.count_control: decode`).
generate:
  count_control: flow
  # the paper's path: the V-VAE's own vertices, no thinning, snapping or hole closing
  # (lato2/generate/refine.py is the CPU default's fix for a V-Flow that places no vertex)
  vertex_oversample: 1
  snap: false
  close:
    close_holes: false
