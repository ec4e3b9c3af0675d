# Paper profile (LATO.2 Implementation Details): laid over params.yaml with
#   lato2 params apply-profile profiles/paper.yaml
# 819,200 points per mesh, 1024^3 fine grid, 64^3 latent, the paper's widths; 8xH100.
sample:
  num_points: 819200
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
