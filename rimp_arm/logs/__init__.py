"""Log sinks for `rimp_arm.engine.runner.run_scenario`: MCAP for Foxglove, Rerun recordings, and
a matplotlib summary figure. The engine never imports this package; pass sinks in:

    from rimp_arm.logs import McapSink, RerunSink, PlotSink
    rimp_arm.run("payload_drop", sinks=[McapSink("out/run.mcap"), RerunSink("out/run.rrd")])

Every sink streams: it keeps one block of rows (one simulated second) and writes it, so
memory does not grow with the run's length (PlotSink keeps one value per sampling instant).
"""

from rimp_arm.logs.mcap_sink import McapSink, recover
from rimp_arm.logs.plot import PlotSink
from rimp_arm.logs.rerun_sink import RerunSink

__all__ = ["McapSink", "PlotSink", "RerunSink", "recover"]
