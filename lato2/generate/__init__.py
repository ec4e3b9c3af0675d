"""Generation (layer 8): condition cloud -> S -> V-Flow -> V-VAE decoder (vertices) ->
T-Flow -> T-VAE decoder (edges) -> faces (``pipeline``), the user command behind
`lato2 generate` (``files``), and the `generate` / `eval-generate` / `evaluate` stages
(``stage``, ``evaluate``, ``anchor``, ``tables``). This file imports nothing."""
