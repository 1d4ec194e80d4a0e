# tether-rhc: make demo | make test | make bench
# Every target first runs an idempotent bootstrap of .venv (a no-op when pyproject.toml is unchanged).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# One BLAS / OpenMP thread: on two cores default threading makes small solves 5-100x slower.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1

.PHONY: all bootstrap demo test bench lint clean

all: test

bootstrap: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch first, exactly this version: it is the CPU wheel; anything else pulls a CUDA build.
	$(BIN)/python -m pip install --quiet "torch==2.13.0"
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/python -c "import torch, sys; sys.exit('torch is a CUDA build: ' + str(torch.version.cuda)) if torch.version.cuda else print('torch', torch.__version__, 'CPU build')"
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check tether_env controllers agents scripts tests
	$(BIN)/ruff format --check tether_env controllers agents scripts tests

test: lint
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	$(BIN)/python scripts/table1.py
	mkdir -p results
	$(BIN)/python scripts/retrieval.py --plot results/fig2.png
	$(BIN)/python scripts/benchmark.py --quick --out results/

bench: $(STAMP)
	$(BIN)/python scripts/bench.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
