#!/usr/bin/env bash
# Fresh-machine setup: a local venv with the CPU build of torch pinned (an unpinned torch pulls
# a multi-GB CUDA build), then lato2 itself in editable mode with its dev tools (the dev extra
# also holds what the tests of the optional parts need: dask[distributed], dvc-s3, moto[server]).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then python3 -m venv .venv; fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -e ".[dev]"
