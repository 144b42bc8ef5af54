"""The engine: a run of one scenario per simulation on one batch, a controller interval at
a time (`runner`: setup, controller bank, event schedule, metrics, the loop, `run`)."""
