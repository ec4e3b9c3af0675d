"""Dense layers that more than one model family uses: masked attention blocks and RoPE
(``layers``, ``masks``), Fourier and vertex embeddings (``vertex_embed``), the asymmetric
focal and KL losses (``losses``), and model save/load as ``name.json`` + safetensors (``io``).
"""
