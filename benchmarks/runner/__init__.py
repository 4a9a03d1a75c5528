"""
The benchmark runner behind ``benchmarks/run.py`` (whose docstring is the user's guide), in rooms, each importing
only rooms above it in this list:

- ``version``: which sb3-cair a process imports (its commit), for every record the benchmarks write;
- ``rows``: the rows (data only);
- ``profiles``: the budgets and profiles (data only);
- ``cell``: one cell: its zoo command, its folder and ``cell.json``, its resume point, its Monitor files' timeline;
- ``backend``: what a backend does, and starting a cell's process;
- ``local``: the local backend (processes on this machine);
- ``ray_backend``: the Ray backend (one task per cell);
- ``cli``: the command line, and the loop that runs a profile's cells on a backend.
"""
