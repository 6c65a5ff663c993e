"""Rerun recordings (.rrd) of evaluated episodes and of passive videos with their graphs,
each with a default blueprint made in code, to open with ``rerun FILE.rrd``."""
