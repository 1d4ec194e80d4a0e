# tether-rhc: make test | make demo | make bench
# Every target first runs an idempotent bootstrap of .venv (a no-op when pyproject.toml is unchanged).
# The first interpreter on PATH that runs and is at least 3.11 (pyproject's requires-python);
# 3.11 first, because our machines keep the CPU wheel of torch for it.  `make PYTHON=...` overrides.
PYTHON ?= $(firstword $(foreach p,python3.11 python3.12 python3.13 python3,\
	$(shell $(p) -c 'import sys; print("$(p)") if sys.version_info >= (3, 11) else None' 2>/dev/null)))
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
	@test -n "$(PYTHON)" || { echo "tether-rhc needs Python >= 3.11: none of python3.11, python3.12, python3.13, python3 on PATH is one; run make PYTHON=/path/to/python3.11" >&2; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# The CPU wheel of torch first, where a local wheel or index has it (ours do); otherwise the
	# project's torch range below resolves as usual.
	$(BIN)/python -m pip install --quiet "torch==2.13.0+cpu" 2>/dev/null \
		|| echo "no CPU wheel of torch 2.13.0 here: torch comes from pyproject's range"
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/python -c "import torch; print('torch', torch.__version__, 'CUDA ' + torch.version.cuda + ' build (runs on a CPU too)' if torch.version.cuda else 'CPU build')"
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check tether_env controllers agents scripts tests
	$(BIN)/ruff format --check tether_env controllers agents scripts tests

# The kernel tests run twice: compiled, and with NUMBA_DISABLE_JIT=1 so that the kernels' Python
# source itself is checked against the numpy reference (and covered).
test: lint
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q tests/test_kernels_*.py
	$(BIN)/python -m pytest -q

# The results pages under docs/results/ and the README's headline table are written here, by the
# scripts that measure them.
demo: $(STAMP)
	$(BIN)/python scripts/table1.py --page docs/results/table1.md
	$(BIN)/python scripts/retrieval.py --plot docs/fig2.png --page docs/results/retrieval.md
	$(BIN)/python scripts/benchmark.py --quick --out docs/results/benchmark \
		--page docs/results/benchmark.md --readme README.md

bench: $(STAMP)
	$(BIN)/python scripts/bench.py --page docs/results/speed.md

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
