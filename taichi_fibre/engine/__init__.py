"""The Taichi engine: knows nothing of YAML or the command line."""
import os

# Keep stdout clean for --json: Taichi prints a banner on import unless told not to.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
