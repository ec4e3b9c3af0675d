# The lato2 DAG. Each stage is one `lato2 <stage>` command (pipeline/), a thin layer over the
# lato2 package. Params are declared per section, so e.g. changing sample.num_points reruns
# `sample` (and what depends on it) only.
stages:
  ingest:
    cmd: lato2 ingest --src data/raw --out build/ingest --params params.yaml
    deps:
      - data/raw
      - lato2/mesh
      - lato2/utils
      - lato2/config/ingest.py
      - pipeline/ingest.py
    params:
      - ingest
    outs:
      - build/ingest/meshes
      - build/ingest/manifest.csv
    metrics:
      - build/ingest/summary.json

  synth:
    cmd: lato2 synth --out build/synth --params params.yaml
    deps:
      - lato2/synth
      - lato2/mesh
      - lato2/utils
      - lato2/config/synth.py
      - pipeline/synth.py
    params:
      - seed
      - synth
    outs:
      - build/synth/meshes
      - build/synth/manifest.csv
      - build/synth/preview.png
    metrics:
      - build/synth/summary.json

  sample:
    cmd: lato2 sample --src build/ingest --src build/synth --out build/samples --params params.yaml
    deps:
      - build/ingest/meshes
      - build/ingest/manifest.csv
      - build/synth/meshes
      - build/synth/manifest.csv
      - lato2/data
      - lato2/mesh/polymesh.py
      - lato2/mesh/obj.py
      - lato2/grid.py
      - lato2/utils
      - lato2/config/sample.py
      - lato2/config/grid.py
      - lato2/config/split.py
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
    metrics:
      - build/samples/summary.json
