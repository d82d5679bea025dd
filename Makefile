# Set-up and everyday targets. `make setup` works from a clean clone with only Python installed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# envs: MiniGrid and highway-env, so the bring-your-own-environment tests run (CI too);
# docs: the documentation site's builder.
EXTRAS ?= dev,ray,envs,docs

.PHONY: setup test test-fast lint reproduce docs clean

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

# The documentation site (site/): docs/*.md, README.md as its home page, and the API
# reference from the docstrings; --strict turns every warning (a broken link) into a failure.
docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache .mypy_cache .ruff_cache
