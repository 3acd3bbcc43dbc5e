PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test bench clean

$(BIN)/activate:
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
