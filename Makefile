# The two commands a newcomer needs:  make demo  |  make test
# Both create .venv with everything installed on first use (Python >= 3.10 and pip are all they need).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
TORCH  ?= torch==2.14.1 torchvision==0.29.1

.PHONY: demo test bench lint system-deps clean

$(STAMP): setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(TORCH)
	$(BIN)/python -m pip install -q -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/trumans-vision demo

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .

# Optional system packages: Chromium for the label checker's browser test, Mesa EGL for the
# rasterizer benchmark's OpenGL peer. Needs root and apt-get; tests skip what is absent.
system-deps:
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium libegl1 libgl1-mesa-dri libegl-mesa0 >/dev/null

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e ".[bench]"
	$(BIN)/python bench/raster.py
	$(BIN)/python bench/render_job.py
	$(BIN)/python bench/train_step.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
