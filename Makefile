# The two README commands: `make run` (the main job: the paper's experiment) and `make test`.
# Both create .venv on first use. torch==2.13.0 is installed first: on these machines it is a CPU
# build on local disk, while letting pip resolve `torch` freely can pull a CUDA build of several GB.
# Elsewhere PyPI's torch==2.13.0 is that CUDA build; for the CPU build anywhere, take torch from PyTorch's
# CPU wheel index: `make install TORCH_INDEX=https://download.pytorch.org/whl/cpu` (the default, empty, uses
# pip's own configuration: what these machines, which reach no other index, need).

PYTHON ?= python3
TORCH_INDEX ?=
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install run smoke random test test-quick lint

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0 $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/python -m pip install --quiet -e ".[test,plot,study,video,zoo,hub,ray]"
	touch $@

run: install
	$(BIN)/ml10-maml reproduce --out runs/paper

smoke: install
	$(BIN)/ml10-maml reproduce --out runs/smoke --smoke

random: install
	$(BIN)/python examples/random_policy_ml10.py

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# The suite in one process more than there are usable cores, at most 4 (pytest-xdist; the tests that start Ray
# share one of them): many tests spend part of their time waiting for programs they start, and a third process
# fills those waits on 2 cores. `python -m pytest` alone runs it in one process, as does `-n 0`.
TEST_PROCESSES ?= $(shell echo $$(( $$(nproc) + 1 )))
test: lint
	$(BIN)/python -m pytest -n $(TEST_PROCESSES) --maxprocesses 4 --dist loadgroup

# For development, not CI: the tests a change usually needs (docs/development.md), then the two guards a refactor
# most needs (the import contract and the pinned digests, which start programs); make test runs them all.
test-quick: install
	$(BIN)/python -m pytest -m "not slow and not ray and not render and not subprocess"
	$(BIN)/python -m pytest tests/test_import_layers.py tests/sb3_maml/maml_trpo/test_pinned_results.py
