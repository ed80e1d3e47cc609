#!/usr/bin/env python3
"""Runs `rvas_gym.experiments.paper` (the `rvas-paper` command): see `--help`."""
from rvas_gym.experiments.paper import main
raise SystemExit(main())
