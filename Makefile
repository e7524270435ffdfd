# Two commands for a newcomer: `make run` (the paper's scenario) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: run test test-fast fmu lint jsdeps chromium fmitools bench clean

# pip's own chatter goes to a file, shown only if the install fails
$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit("acv-cosim needs Python >= 3.11, found " + sys.version.split()[0]) if sys.version_info < (3, 11) else None'
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@echo "installing acv-cosim and its test tools into $(VENV) (log: $(VENV)/pip-install.log)"
	@($(BIN)/python -m pip install --upgrade pip && $(BIN)/python -m pip install -e '.[test]') \
		> $(VENV)/pip-install.log 2>&1 || (tail -40 $(VENV)/pip-install.log; exit 1)
	@touch $(STAMP)

fmu: $(STAMP)
	@$(BIN)/acv fmu build

run: fmu
	$(BIN)/acv sim --scenario paper --plot logs/figures

lint: $(STAMP)
	$(BIN)/ruff check .

# Foxglove's own TypeScript readers, for tests/test_foxglove_readers.py, and Foxglove Studio 1.48's
# web build with Debian's Chromium, for tests/test_foxglove_studio.py (each skipped where missing)
jsdeps: chromium
	@if command -v npm > /dev/null; then for d in tests/js tests/js/studio; do \
		npm ci --prefix $$d --no-audit --no-fund --loglevel=error >> $(VENV)/npm-install.log 2>&1 \
		|| { tail -20 $(VENV)/npm-install.log; exit 1; }; done; fi

# Debian's Chromium, installed where it is missing and apt-get may be used (root); else the test skips
chromium:
	@command -v chromium > /dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get > /dev/null && \
		echo "installing chromium (log: $(VENV)/apt-chromium.log)" && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium > $(VENV)/apt-chromium.log 2>&1 \
		|| (apt-get update -q >> $(VENV)/apt-chromium.log 2>&1 && \
		    DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >> $(VENV)/apt-chromium.log 2>&1) \
		|| echo "chromium could not be installed: tests/test_foxglove_studio.py will skip"; } || true

# The libraries ../shared/fmi-tools/bin/fmusim needs (its README), installed where missing and
# apt-get may be used (root); else the tests that run it skip, naming why
FMUSIM_LIBS := libxml2 libminizip1 libsundials-cvode6 zlib1g
fmitools:
	@dpkg -s $(FMUSIM_LIBS) > /dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get > /dev/null && \
		echo "installing fmusim's libraries (log: $(VENV)/apt-fmitools.log)" && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q $(FMUSIM_LIBS) > $(VENV)/apt-fmitools.log 2>&1 \
		|| (apt-get update -q >> $(VENV)/apt-fmitools.log 2>&1 && \
		    DEBIAN_FRONTEND=noninteractive apt-get install -y -q $(FMUSIM_LIBS) >> $(VENV)/apt-fmitools.log 2>&1) \
		|| echo "fmusim's libraries could not be installed: the tests that run fmusim will skip"; } || true

# Three pytest workers, each module on one (a module's autopilot boots once): most of the suite
# waits on wall-clock flights, so on a 2-CPU VM two workers keep 1.2 CPUs busy and three 1.6
# (16.2 against 12.9 minutes, /usr/bin/time on the whole suite). The 20 slowest tests are listed.
TEST_WORKERS ?= 3
test: fmu lint jsdeps fmitools
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadscope --durations=20

# Everything but the tests marked sitl (a real autopilot boots) or slow (over 5 s): a developer's quick check
test-fast: fmu lint fmitools
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadscope -m "not sitl and not slow" --durations=10

bench: fmu
	$(BIN)/python bench/fmu_step.py

clean:
	rm -rf build
