"""Claims as declarations, judged with intervals into HOLDS / FAILS / UNDECIDED (issue 28):
`declare` (the declaration types and the TOML reader), `stats` (intervals and the
three-valued verdict), `judge` (the runs), `command` (`rimp-arm judge`, the report).

Heavy imports (the engine, arch, scipy) are inside functions: the CLI imports `command` to
build its parser."""
