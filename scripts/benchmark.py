#!/usr/bin/env python3
"""Runs `rvas_gym.experiments.benchmark` (the `rvas-benchmark` command): see `--help`."""
from rvas_gym.experiments.benchmark import main
raise SystemExit(main())
