# Two entry points that work on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup demo test lint bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/python -c "from purevfh.engine.warmup import warm_up; warm_up()"  # compile + cache kernels
	touch $@

setup: $(BIN)/.installed

demo: setup
	$(BIN)/purevfh run configs/seed.toml
	$(BIN)/purevfh sweep configs/seed_study.toml
	$(BIN)/purevfh report seed_study -o reports/seed_study/

test: setup
	$(BIN)/ruff check purevfh tests
	$(BIN)/pytest -n 2

lint: setup
	$(BIN)/ruff check purevfh tests

bench: setup
	$(BIN)/purevfh bench

clean:
	rm -rf $(VENV) build *.egg-info
