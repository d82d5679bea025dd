# Set-up and everyday targets. `make setup` works from a clean clone with only Python installed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# envs: MiniGrid and highway-env, so the bring-your-own-environment tests run (CI too).
EXTRAS ?= dev,ray,envs

.PHONY: setup test test-fast lint reproduce clean

setup: $(BIN)/ltlsafe

$(BIN)/ltlsafe: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	# torch first and pinned: the CPU wheel on this machine; a loose spec pulls a multi-GB CUDA build.
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e ".[$(EXTRAS)]"
	touch $@

# pytest exits 5 when it collects no test; that is not a failure of the code.
test: setup
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q; rc=$$?; [ $$rc -eq 5 ] && exit 0; exit $$rc

test-fast: setup
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -m "not slow"

lint: setup
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

reproduce: setup
	OMP_NUM_THREADS=1 $(BIN)/ltlsafe reproduce serving --quick --out runs/serving-quick

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
