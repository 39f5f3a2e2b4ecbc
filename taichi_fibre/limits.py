"""What the engine can hold: the bounds of every integer a scenario or an option gives it.

Imported by the scenario schema and by the command line (which checks its
options before anything is read), so it imports nothing.
"""

MAX_STEPS = 2_000_000_000  # step counts and step intervals: the kernels count steps in int32
MAX_SEED = 2**32 - 1       # numpy seeds: 0 .. 2**32 - 1
MAX_COUNT = 2**31 - 1      # fibres, batch sizes, evaluations, rows: indexed in int32 (memory refuses far fewer)
