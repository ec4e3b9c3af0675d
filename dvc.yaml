# The lato2 DAG. Each stage is one `lato2 <stage>` command (pipeline/), a thin layer over the
# lato2 package. Params are declared per section, so e.g. changing sample.num_points reruns
# `sample` (and what depends on it) only.
stages:
  ingest:
    cmd: lato2 ingest --src data/raw --out build/ingest --params params.yaml
    deps:
      - data/raw
      - lato2/__init__.py
      - lato2/config
      - lato2/distributed
      - lato2/mesh
      - lato2/utils
      - pipeline/common.py
      - pipeline/ingest.py
    params:
      - ingest
    outs:
      - build/ingest/meshes
      - build/ingest/manifest.csv
      - build/ingest/report.json
    metrics:
      - build/ingest/summary.json

  synth:
    cmd: lato2 synth --out build/synth --params params.yaml
    deps:
      - lato2/__init__.py
      - lato2/config
      - lato2/mesh
      - lato2/synth
      - lato2/utils
      - pipeline/common.py
      - pipeline/synth.py
    params:
      - seed
      - synth
    outs:
      - build/synth/meshes
      - build/synth/manifest.csv
      - build/synth/preview.png
      - build/synth/report.json
    metrics:
      - build/synth/summary.json

  sample:
    cmd: lato2 sample --src build/ingest --src build/synth --out build/samples --params params.yaml
    deps:
      - build/ingest/meshes
      - build/ingest/manifest.csv
      - build/synth/meshes
      - build/synth/manifest.csv
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/distributed
      - lato2/grid.py
      - lato2/mesh
      - lato2/utils
      - pipeline/common.py
      - pipeline/sample.py
    params:
      - seed
      - sample
      - grid
      - split
    outs:
      - build/samples/shards
      - build/samples/index.json
      - build/samples/manifest.csv
      - build/samples/report.json
    metrics:
      - build/samples/summary.json

  train-vvae:
    cmd: lato2 train-vvae --store build/samples --out build/vvae --params params.yaml
    deps:
      - build/samples/shards
      - build/samples/index.json
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/grid.py
      - lato2/mesh
      - lato2/metrics
      - lato2/nn
      - lato2/sparse
      - lato2/train
      - lato2/utils
      - lato2/vvae
      - pipeline/common.py
      - pipeline/ddp.py
      - pipeline/vae.py
      - pipeline/vvae.py
    params:
      - seed
      - grid
      - vvae
      - data
    outs:
      - build/vvae/model.json
      - build/vvae/model.safetensors
      - build/vvae/val_vertices.png
      - build/vvae/scores.json
      - build/vvae/checkpoints:
          persist: true
          cache: false
      - build/vvae/live:
          persist: true
          cache: false
    metrics:
      - build/vvae/metrics.json

  train-tvae:
    cmd: lato2 train-tvae --store build/samples --out build/tvae --params params.yaml
    deps:
      - build/samples/shards
      - build/samples/index.json
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/flow
      - lato2/grid.py
      - lato2/mesh
      - lato2/metrics
      - lato2/nn
      - lato2/topology
      - lato2/train
      - lato2/tvae
      - lato2/utils
      - pipeline/common.py
      - pipeline/ddp.py
      - pipeline/vae.py
      - pipeline/tvae.py
    params:
      - seed
      - tvae
      - topo
      - metrics
      - data
    outs:
      - build/tvae/model.json
      - build/tvae/model.safetensors
      - build/tvae/val_wireframes.png
      - build/tvae/scores.json
      - build/tvae/checkpoints:
          persist: true
          cache: false
      - build/tvae/live:
          persist: true
          cache: false
    metrics:
      - build/tvae/metrics.json

  cache-latents:
    cmd: lato2 cache-latents --store build/samples --vvae build/vvae --tvae build/tvae --out build/latents --params params.yaml
    deps:
      - build/samples/shards
      - build/samples/index.json
      - build/vvae/model.json
      - build/vvae/model.safetensors
      - build/tvae/model.json
      - build/tvae/model.safetensors
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/grid.py
      - lato2/latents
      - lato2/mesh
      - lato2/nn
      - lato2/sparse
      - lato2/topology
      - lato2/tvae
      - lato2/utils
      - lato2/vvae
      - pipeline/common.py
      - pipeline/latents.py
    params:
      - latents
    outs:
      - build/latents/shards
      - build/latents/index.json
      - build/latents/stats.json
      - build/latents/summary.json

  train-tflow:
    cmd: lato2 train-tflow --latents build/latents --store build/samples --tvae build/tvae --out build/tflow --params params.yaml
    deps:
      - build/latents/shards
      - build/latents/index.json
      - build/latents/stats.json
      - build/samples/shards
      - build/samples/index.json
      - build/tvae/model.json
      - build/tvae/model.safetensors
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/flow
      - lato2/grid.py
      - lato2/mesh
      - lato2/metrics
      - lato2/nn
      - lato2/sparse
      - lato2/tflow
      - lato2/topology
      - lato2/train
      - lato2/tvae
      - lato2/utils
      - lato2/vvae
      - pipeline/common.py
      - pipeline/ddp.py
      - pipeline/tflow.py
    params:
      - seed
      - tflow
      - topo
      - metrics
      - data
    outs:
      - build/tflow/model.json
      - build/tflow/model.safetensors
      - build/tflow/latent_stats.json
      - build/tflow/val_wireframes.png
      - build/tflow/scores.json
      - build/tflow/checkpoints:
          persist: true
          cache: false
      - build/tflow/live:
          persist: true
          cache: false
    metrics:
      - build/tflow/metrics.json

  train-vflow:
    cmd: lato2 train-vflow --latents build/latents --store build/samples --vvae build/vvae --out build/vflow --params params.yaml
    deps:
      - build/latents/shards
      - build/latents/index.json
      - build/latents/stats.json
      - build/samples/shards
      - build/samples/index.json
      - build/vvae/model.json
      - build/vvae/model.safetensors
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/flow
      - lato2/grid.py
      - lato2/mesh
      - lato2/metrics
      - lato2/nn
      - lato2/sparse
      - lato2/train
      - lato2/utils
      - lato2/vflow
      - lato2/vvae
      - pipeline/common.py
      - pipeline/ddp.py
      - pipeline/vflow.py
    params:
      - seed
      - vflow
      - latents.dilation
      - generate.count_control
      - data
    outs:
      - build/vflow/model.json
      - build/vflow/model.safetensors
      - build/vflow/latent_stats.json
      - build/vflow/checkpoints:
          persist: true
          cache: false
      - build/vflow/live:
          persist: true
          cache: false
      - build/vflow/scores.json
    metrics:
      - build/vflow/metrics.json

  # every mesh of generate.split from its own stored points, beside the Poisson anchor
  generate:
    cmd: lato2 eval-generate --store build/samples --models build --out build/generate/scores.json --meshes build/generate/meshes --gallery build/generate/gallery.png --params params.yaml
    deps:
      - build/samples/shards
      - build/samples/index.json
      - build/vvae/model.json
      - build/vvae/model.safetensors
      - build/tvae/model.json
      - build/tvae/model.safetensors
      - build/vflow/model.json
      - build/vflow/model.safetensors
      - build/vflow/latent_stats.json
      - build/tflow/model.json
      - build/tflow/model.safetensors
      - build/tflow/latent_stats.json
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/flow
      - lato2/edit
      - lato2/generate
      - lato2/grid.py
      - lato2/mesh
      - lato2/metrics
      - lato2/nn
      - lato2/sparse
      - lato2/tflow
      - lato2/topology
      - lato2/tvae
      - lato2/utils
      - lato2/vflow
      - lato2/vvae
      - pipeline/common.py
      - pipeline/generate.py
    params:
      - seed
      - generate
      - vflow
      - tflow
      - topo
      - metrics
      - latents.dilation
    outs:
      - build/generate/meshes
      - build/generate/gallery.png
      - build/generate/scores.json
    metrics:
      - build/generate/metrics.json

  # the paper's Tables 1, 2 and 5 and the vertex-count control, at the default scale
  evaluate:
    cmd: lato2 evaluate --store build/samples --models build --generated build/generate --out build/evaluate/tables.json --params params.yaml
    deps:
      - build/samples/shards
      - build/samples/index.json
      - build/generate/scores.json
      - build/vvae/model.json
      - build/vvae/model.safetensors
      - build/tvae/model.json
      - build/tvae/model.safetensors
      - build/vflow/model.json
      - build/vflow/model.safetensors
      - build/vflow/latent_stats.json
      - build/tflow/model.json
      - build/tflow/model.safetensors
      - build/tflow/latent_stats.json
      - lato2/__init__.py
      - lato2/config
      - lato2/data
      - lato2/flow
      - lato2/edit
      - lato2/generate
      - lato2/grid.py
      - lato2/mesh
      - lato2/metrics
      - lato2/nn
      - lato2/sparse
      - lato2/tflow
      - lato2/topology
      - lato2/tvae
      - lato2/utils
      - lato2/vflow
      - lato2/vvae
      - pipeline/common.py
      - pipeline/generate.py
    params:
      - seed
      - generate
      - vflow
      - tflow
      - topo
      - metrics
      - latents.dilation
    outs:
      - build/evaluate/tables.json:
          cache: false
    metrics:
      - build/evaluate/metrics.json:
          cache: false

# Training curves (dvclive). Top-level, so they are not outputs themselves: the live/ folders
# are persistent stage outputs, kept across reruns for resume.
plots:
  - build/vvae/live/plots/metrics:
      x: step
  - build/tvae/live/plots/metrics:
      x: step
  - build/tflow/live/plots/metrics:
      x: step
  - build/vflow/live/plots/metrics:
      x: step
