# rvas-gym: every target bootstraps .venv on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
# The CPU build of PyTorch; a GPU user installs their CUDA build of torch into .venv first
# (make install keeps a torch that is already there).
TORCH_SPEC ?= torch==2.13.0
STAMP  := $(VENV)/.installed

.PHONY: install test demo bench paper assets videos clean

install: $(STAMP)

$(STAMP): pyproject.toml setup.py rvas_gym/sim/_kernel.c rvas_gym/sim/_kernel_layout.h rvas_gym/estimation/_estimator.c
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PY) -c "import torch" 2>/dev/null || $(PIP) install --quiet "$(TORCH_SPEC)"
	$(PIP) install --quiet -e ".[train,dev]"
	touch $(STAMP)

# the test files spread over the cores (pytest-xdist; a file's tests stay in one worker, so its
# module fixtures are built once)
test: install
	$(PY) -m pytest -q -n auto --dist loadfile

demo: install
	$(PY) -m rvas_gym.experiments.evaluate --shipped --episodes 3 --max-steps 500 --out out/demo

bench: install
	$(PY) -m rvas_gym.experiments.benchmark

paper: install
	$(PY) -m rvas_gym.experiments.paper --out out/paper

# each shipped agent beside the heuristic on a held-out episode: docs/videos/<id>-agent-vs-heuristic.mp4
videos: install
	$(PY) -m rvas_gym.experiments.evaluate --shipped-videos docs/videos

assets: install
	$(PY) -m rvas_gym.sim.urdf

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
