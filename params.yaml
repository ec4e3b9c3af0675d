# Default (embedded CPU) scale. Every knob lives here; lato2/config validates it.
# Paper scale: lato2 params apply-profile profiles/paper.yaml  (see README).
seed: 0
ingest:
  extensions:
  - .obj
  - .ply
  - .off
  - .stl
  - .glb
  - .gltf
  merge_close_vertices: true
  merge_threshold: 1.0e-06
  remove_duplicates: true
  remove_degenerate: true
  remove_unreferenced: true
  repair_non_manifold: true
  drop_small_components: false
  min_component_fraction: 0.01
  min_vertices: 4
  max_vertices: 20000
  max_file_mb: 256.0
  max_reject_fraction: 0.5
  workers: 2
  mesh_timeout_s: 600.0
synth:
  count: 200
  max_vertices: 4000
  workers: 2
  compose_fraction: 0.3
  max_parts: 4
  subdivide_fraction: 0.4
  deform_fraction: 0.5
  triangulate_fraction: 0.25
  preview_count: 12
sample:
  num_points: 8192
  normalize_vdf: false
  meshes_per_shard: 64
  workers: 2
  zstd_level: 3
# How ingest and sample run their shards (README, Scale-out). No stage declares this section:
# the outputs are byte-identical for any setting, so changing it reruns nothing.
executor:
  kind: local        # local | dask
  scheduler: null    # dask: tcp://host:8786; null starts a LocalCluster of <stage>.workers
  shard_count: null  # dask: tasks per stage; null = one per worker thread
grid:
  fine_res: 128
  latent_res: 16
split:
  val_fraction: 0.1
  test_fraction: 0.1
  salt: ""
metrics:
  num_points: 10000
topo:
  max_face_sides: 32
  weak_edge_prob: 0.5
data: {use_synthetic: true}
vvae:
  point_width: 32
  enc_base_channels: 8
  enc_max_channels: 64
  enc_blocks: 1
  width: 64
  heads: 4
  enc_depth: 2
  dec_depth: 2
  mlp_ratio: 4.0
  attention: full
  window: 8
  latent_channels: 128
  latent_support: store
  dec_base_channels: 8
  dec_max_channels: 64
  dec_blocks: 1
  cross_heads: 4
  latent_skip: true
  prune_threshold: 0.5
  prune_thresholds: []
  calibrate_meshes: 16
  prune_prior: 0.01
  offset_head: true
  vdf_downsample: false
  # the hash sketch of the vertices (vertex_pool + sketch_readout) reconstructs best and no
  # flow could generate it; at this scale the decoder reading the condition's points, with
  # the latent all but empty (kl_weight 0.1), is what a V-Flow's samples decode best from
  # (docs/experiments.md, Session 21)
  vertex_pool: false
  sketch_readout: false
  sketch_tree: true
  sketch_codes: learned  # or fourier (needs sketch_tree false): smooth codes a flow can average
  decoder_points: true  # every decoder level reads the surface points in its voxels
  focal_weight: 1.0
  focal_level_weights: []
  focal_gamma_neg: 4.0
  focal_gamma_pos: 1.0
  focal_clip: 0.05
  offset_weight: 1.0
  kl_weight: 0.1
  backend: torch
  train_points: 8192
  num_threads: 1
  plot_meshes: 4
  train:
    lr: 0.003
    weight_decay: 0.0
    betas: [0.9, 0.999]
    batch_size: 2
    grad_clip: 1.0
    ema: 0.0
    schedule: cosine
    warmup_steps: 20
    min_lr_ratio: 0.05
    max_steps: 1000  # 1200 until session 10: val vertex F1 0.9462 vs 0.9468 (docs/experiments.md)
    checkpoint_every: 300
    log_every: 10
    eval_every: 0
    num_workers: 0
    seed: 0
    amp: bf16
    device: auto
    procs: 0  # DDP processes through torchrun; 0 = one per CPU core (or GPU)
    ddp_find_unused: false
    progress: true
tvae:
  bins: 1024
  fourier_width: 48
  width: 64
  heads: 4
  enc_depth: 3
  dec_depth: 1
  mlp_ratio: 4.0
  latent_dim: 48
  rope: true
  rope_base: 10000.0
  edge_hidden: 128
  edge_depth: 1
  edge_rank: 0
  edge_coord_scale: 0.0
  offset_sketch: true
  sketch_features: 64
  sketch_sigma: 4.0
  sketch_radius: 3.0
  sketch_solve_k: 64
  deterministic: false
  dense_mask_max_n: 4096
  knn_k: 16
  num_random_negatives: 8
  kl_weight: 0.0001
  neg_weight: 1.0
  focal_gamma_neg: 4.0
  focal_gamma_pos: 1.0
  focal_clip: 0.05
  threshold: 0.5
  chunk_size: 65536
  pair_mode: knn
  infer_knn_k: 64
  calibrate_meshes: 16
  max_vertices: 1024
  recover_max_degree: 8.0
  plot_meshes: 4
  num_threads: 1
  train:
    lr: 0.002
    weight_decay: 0.0
    betas: [0.9, 0.999]
    batch_size: 2
    grad_clip: 1.0
    ema: 0.0
    schedule: cosine
    warmup_steps: 20
    min_lr_ratio: 0.05
    max_steps: 2000  # 2400 until session 9: the DAG budget (docs/experiments.md, Session 9)
    checkpoint_every: 300
    log_every: 10
    eval_every: 0
    num_workers: 0
    seed: 0
    amp: bf16
    device: auto
    procs: 0  # DDP processes through torchrun; 0 = one per CPU core (or GPU)
    ddp_find_unused: false
    progress: true
# Latent cache: both VAEs' posterior means per stored mesh (lato2 cache-latents)
latents:
  meshes_per_shard: 64
  num_threads: 1
  vvae_support: points  # the cells of the stored points: the structure S of generation
  dilation: 0
# T-Flow: velocity network over per-vertex T-VAE latents (lato2 train-tflow). The paper gives
# no sizes; these are CPU-scale, the paper profile takes TRELLIS-like ones.
tflow:
  width: 96
  heads: 4
  depth: 4
  mlp_ratio: 4.0
  fourier_width: 48
  bins: 1024
  rope: true
  rope_base: 10000.0
  latent_dim: 48  # = tvae.latent_dim
  qk_norm: true
  qk_logit_scale: null  # QK-norm's learned temperature starts here (null: plain QK-norm)
  attention: full  # or knn: each vertex attends to its attn_k nearest
  attn_k: 32
  time_freq_dim: 256
  cg: true
  cg_res: 16  # = grid.latent_res
  cg_channels: 32
  cg_tokens_res: 4
  cg_dropout: 0.1
  dense_mask_max_n: 4096
  num_threads: 1
  max_vertices: 1024
  token_budget: 1024
  t_distribution: logit_normal
  t_mean: 0.0
  t_std: 1.0
  steps: 4  # sketch: val edge F1 is the same at 1, 2, 4, 8 and 24 (docs/experiments.md)
  rescale: 1.0
  plot_meshes: 4
  objective: flow
  # sketch (CPU scale): the network scores candidate pairs and predicts the clean latent
  # through the T-VAE's offset-sketch basis; velocity: the paper's direct v output
  parametrisation: sketch
  edge_weight: 1.0
  pair_k: 32
  pair_features: basic  # extended: + mutual rank, shared neighbours, PCA normals (lato2/tflow/pair_geometry.py)
  edge_hidden: 128
  edge_depth: 2
  centre_tokens: false  # true: the residual stream stays centred per mesh (docs/experiments.md)
  zt_readout: false  # true: the pair head reads z_t (denoising F1 0.98) but samples worse (docs/experiments.md)
  self_condition: false  # true: it also reads its last guess; samples worse still (docs/experiments.md)
  # dev set (docs/experiments.md, Session 11): 0.4 and the T-VAE's probabilities gave edge /
  # face F1 0.722 / 0.342, CD-L1 0.0242; 0.3 with the flow's weights, weak below 0.35,
  # 0.734 / 0.366 / 0.0197
  sketch_threshold: 0.3
  face_weak_prob: 0.35
  train:
    lr: 0.002
    weight_decay: 0.0
    betas: [0.9, 0.999]
    batch_size: 2
    grad_clip: 1.0
    ema: 0.0
    schedule: cosine
    warmup_steps: 20
    min_lr_ratio: 0.05
    max_steps: 500
    checkpoint_every: 200
    log_every: 10
    eval_every: 0
    num_workers: 0
    seed: 0
    amp: bf16
    device: auto
    procs: 0  # DDP processes through torchrun; 0 = one per CPU core (or GPU)
    ddp_find_unused: true  # a sample with c_g dropped leaves the context CNN unused
    progress: true
# V-Flow: sparse flow transformer over the V-VAE latent on the structure S of the condition
# cloud, with vertex-count control log2 N (lato2 train-vflow). CPU-scale sizes; the paper
# profile takes 12 blocks at TRELLIS widths.
vflow:
  width: 128  # >= latent_channels: a narrower velocity head has rank width
  heads: 4
  depth: 4
  mlp_ratio: 4.0
  qk_norm: true
  qk_logit_scale: null  # QK-norm's learned temperature starts here (null: plain QK-norm)
  rope: true
  rope_base: 10000.0
  attention: full  # or knn: each cell attends to its attn_k nearest cells
  attn_k: 32
  pos_width: 48
  latent_channels: 128  # = vvae.latent_channels
  latent_res: 16  # = grid.latent_res
  time_freq_dim: 256
  cond_points: 2048
  cond_tokens: 64
  cond_group: 32
  cond_width: 64
  cond_normals: true
  cond_local: true  # per-cell PointNet features of the condition points in each cell
  cond_noise: 0.005
  cond_dropout: 0.1
  fourier_width: 48
  t_distribution: logit_normal
  t_mean: 0.0
  t_std: 1.0
  steps: 24
  rescale: 1.0
  cfg: 0.0
  num_threads: 1
  dense_mask_max_n: 4096
  max_cells: 4096
  train:
    lr: 0.002
    weight_decay: 0.0
    betas: [0.9, 0.999]
    batch_size: 2
    grad_clip: 1.0
    ema: 0.0
    schedule: cosine
    warmup_steps: 20
    min_lr_ratio: 0.05
    max_steps: 300
    checkpoint_every: 100
    log_every: 10
    eval_every: 0
    num_workers: 0
    seed: 0
    amp: bf16
    device: auto
    procs: 0  # DDP processes through torchrun; 0 = one per CPU core (or GPU)
    ddp_find_unused: true  # a rank whose condition is dropped leaves the encoder unused
    progress: true
# Generation and the paper's tables at the default scale (lato2 generate / eval-generate /
# evaluate)
generate:
  split: test
  max_meshes: 6  # real meshes first; 0 = every mesh of the split (CPU budget: docs/experiments.md)
  gallery_meshes: 8
  count_scales: [0.5, 1.0, 2.0]
  poisson_depth: 8
  count_control: decode  # or flow: c_vn alone, the paper (docs/experiments.md, Session 9)
  num_threads: 0  # torch default: every core (one process; inference only)
  # geometric refinement (lato2/generate/refine.py; docs/experiments.md, Session 11):
  # decode 4N voxels and keep N by farthest-point sampling, snap them onto the condition,
  # close the short holes after the T-Flow. vertex_oversample 1 + snap/close.close_holes
  # false = the paper's path
  vertex_oversample: 4
  snap: true
  snap_neighbours: 8
  # then spread_iterations rounds in which crowded vertices push apart along the surface
  # and snap again; 0 = off (docs/experiments.md, Session 14)
  spread_iterations: 3
  # the hole closing after the T-Flow (lato2/config/close.py: the rules editing shares);
  # close_holes false also skips min_normal_agreement, off_surface and the flips below
  close:
    close_holes: true
    max_hole_edges: 256
    fill_unit: triangle  # keep each fill triangle that cuts nothing (or: loop, all or none)
    drop_self_intersecting: true  # drop the generated faces that cut another, then close
    regrow_rounds: 3  # drop the faces that block a hole's fill, close again
    centre_fill: true  # then a fan from a new centre vertex closes each hole left, if it cuts nothing
    open_rim_share: 0.5  # a loop with this share of its vertices on the condition's boundary stays open (0 = off)
    refill_plain: false  # needs parts: generation has none (editing's is true)
    bridge: false  # needs parts, as refill_plain
  # min_normal_agreement > 0 first drops the faces that lean off the condition's surface
  # (mean |cos| below it): |NC| up, but vertices can end on no face; 0.4 loses about 2.5%
  # of them (docs/experiments.md, Session 14); 0 = off. After the closing,
  # normal_flip_passes passes of edge flips toward the condition's normals
  min_normal_agreement: 0.4
  # faces with a point farther from the condition than this x the local point spacing
  # are left out, so a gap of the cloud stays open (0 = off)
  off_surface: 1.5
  normal_flip_passes: 4
# Editing (lato2 stitch / transform-part): the stitching junction, then the holes left after
# the T-Flow's faces are closed (bridged across inputs, minimum-area triangles)
edit:
  radius_scale: 2.0
  rings: 1
  rim_gap: 0.25  # facing rims (open loops within 0.25 x the smaller one's size) join the junction
  in_place_keep: true  # in place (--align none / auto): keep every input face, add bridges only
  drop_repeated_faces: true  # stitching drops polygons that repeat another's corners
  hold_together: retry  # off | retry | always: keep junction faces that hold an input's pieces on
  reattach: join  # off | join | fits: put back dropped input faces that reconnect a piece
  # the hole closing around the regenerated vertices (lato2/config/close.py: the rules
  # generation shares; the parts: the inputs, or the moved and unmoved vertices)
  close:
    close_holes: true
    max_hole_edges: 256
    fill_unit: triangle
    drop_self_intersecting: true  # the regenerated faces only; input faces are kept
    regrow_rounds: 3  # drop the regenerated faces that block a hole's fill, close again
    centre_fill: true  # last, a fan from a new centre vertex closes each hole left, if it cuts nothing
    open_rim_share: 0.5  # generation only (editing has no condition boundary: does nothing here)
    refill_plain: true  # each closing ends with a plain fill of the loops still open
    bridge: false  # join the loops of two inputs into one band before filling
  drop_islands: true  # drop regenerated patches that touch no input face
