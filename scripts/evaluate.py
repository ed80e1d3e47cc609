#!/usr/bin/env python3
"""Runs `rvas_gym.evaluate` (the `rvas-evaluate` command): see `--help`."""
from rvas_gym.evaluate import main
raise SystemExit(main())
