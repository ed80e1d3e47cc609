#!/usr/bin/env python3
"""Runs `rvas_gym.experiments.evaluate` (the `rvas-evaluate` command): see `--help`."""
from rvas_gym.experiments.evaluate import main
raise SystemExit(main())
