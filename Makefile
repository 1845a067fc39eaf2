# Two commands do everything: `make demo` (the paper's experiments) and `make test`.
# Each creates the virtual environment and installs the project on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-stamp
OUT    ?= results

.PHONY: demo test fast lint bench docs compare clean

$(STAMP): pyproject.toml
	$(PYTHON) -c 'import sys; sys.exit("Python >= 3.11 is required, found " + sys.version.split()[0]) if sys.version_info < (3, 11) else None'
	@echo "creating $(VENV) and installing the project with its test and plot dependencies (numpy, scipy, fmpy,"
	@echo "pythonfmu, pyarrow, dask, pin, matplotlib, ecospy, libcosimpy, ...): about 3 minutes on first use"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --progress-bar off --upgrade pip
	$(BIN)/python -m pip install --progress-bar off -e '.[test,plots]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m cosim demo --out $(OUT)

test: lint
	$(BIN)/python -m pytest

fast: $(STAMP)
	$(BIN)/python -m pytest -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python bench/bench_direct.py
	$(BIN)/python bench/bench_cosim.py
	$(BIN)/python bench/bench_cosim.py --fmus c

docs: $(STAMP)
	$(BIN)/python -m cosim demo --out $(OUT) --update-docs docs
	$(BIN)/python -m cosim compare --out $(OUT)/compare --update-docs docs

compare: $(STAMP)
	$(BIN)/python -m cosim compare --out $(OUT)/compare

clean:
	rm -rf $(VENV) build $(OUT) *.egg-info
