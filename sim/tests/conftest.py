"""Puts sim/ on sys.path so the tests run without installing the package (the venv is shared)."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("MUJOCO_GL", "osmesa")
