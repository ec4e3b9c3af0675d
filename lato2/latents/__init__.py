"""The `cache-latents` stage: both VAEs' posterior means of every stored mesh, for the flows.

It sits above both VAE families and below the flows, which read the cache through
`lato2.data.open_latents` and never import this package."""
