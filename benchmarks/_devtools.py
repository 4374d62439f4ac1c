"""Importing this puts ``devtools/`` (the headless protocol clients, Chromium's launch flags) on
``sys.path``, for the benchmarks run as scripts; pytest finds it through its ``pythonpath``."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "devtools"))
