# Two commands for a newcomer: `make run` (the paper's scenario) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: run test fmu lint bench clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit("acv-cosim needs Python >= 3.11, found " + sys.version.split()[0]) if sys.version_info < (3, 11) else None'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

fmu: $(STAMP)
	$(BIN)/acv fmu build

run: fmu
	$(BIN)/acv sim --scenario paper --plot logs/figures

lint: $(STAMP)
	$(BIN)/ruff check .

test: fmu lint
	$(BIN)/python -m pytest -q

bench: fmu
	$(BIN)/python bench/fmu_step.py

clean:
	rm -rf build
