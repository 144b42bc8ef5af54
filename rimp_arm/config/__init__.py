"""The configuration layer: the scenario schema and its validation (`scenario`), and what
the commands share for their input (`options`: --set values, output paths, signals)."""
