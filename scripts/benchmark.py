#!/usr/bin/env python3
"""Runs `rvas_gym.benchmark` (the `rvas-benchmark` command): see `--help`."""
from rvas_gym.benchmark import main
raise SystemExit(main())
