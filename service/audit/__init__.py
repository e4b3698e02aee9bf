"""The retroactive audit: re-simulate a run's stored history, check it bit for bit, run the
current detectors on it (check.py), act on what it finds (act.py: rollback or repair), from
the CLI (cli.py) or as the daemon's jobs (jobs.py), with its options (options.py, light: the
daemon's process imports it without torch)."""
