"""The studies built on the engine: sweeps on Dask (`sweep`, `cluster`), the paper's
sections 3 and 4 (`reproduce3`, `reproduce`), where the sampled laws hold (`boundary`), and
the sizing figures along the bundled paths (`sizing`)."""
