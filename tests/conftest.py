"""Suite-wide settings. Each area keeps its fixtures in its own folder's conftest.py."""

import os

import matplotlib

# Pictures are rendered to files only: never try to open a window, in CI or anywhere.
matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")
