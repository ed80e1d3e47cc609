#!/usr/bin/env python3
"""Runs `rvas_gym.paper` (the `rvas-paper` command): see `--help`."""
from rvas_gym.paper import main
raise SystemExit(main())
