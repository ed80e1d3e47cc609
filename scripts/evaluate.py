#!/usr/bin/env python3
"""Evaluate controllers side by side: see rvas_gym/evaluate.py (``--help``)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rvas_gym.evaluate import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
