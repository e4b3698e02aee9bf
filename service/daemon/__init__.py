"""The daemon: its core (core.py: runs, commands, the API's state), the registry of runs it
records (registry.py), one worker process per running run (worker.py, started and talked to
through handle.py, its log summaries in summary.py), the memory budget for starting them
(budget.py), and what the CLI does to a daemon's run while no daemon holds it (offline.py)."""
