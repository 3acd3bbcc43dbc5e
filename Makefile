PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test bench clean

$(BIN)/activate:
	@$(PY) -c 'import sys; v = sys.version.split()[0]; sys.exit(0 if sys.version_info >= (3, 11) else f"rovernav needs Python >= 3.11; $(PY) is {v} (give another: make demo PY=python3.12)")'
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.installed: $(BIN)/activate pyproject.toml
	$(BIN)/pip install -q -e '.[test]'
	touch $@

$(VENV)/.bench: $(VENV)/.installed
	$(BIN)/pip install -q -e '.[test,bench]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/python -m rovernav.experiments.demo

test: $(VENV)/.bench
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/python -m pytest

bench: $(VENV)/.bench
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/dqn_training_speed.py
	$(BIN)/python benchmarks/dqn_update_ceiling.py
	$(BIN)/python benchmarks/ddpg_training_speed.py
	$(BIN)/python benchmarks/position_throughput.py
	$(BIN)/python benchmarks/peak_memory.py

clean:
	rm -rf $(VENV) demo_out .jax_cache
