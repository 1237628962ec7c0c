# The two commands of the README:  `make sim`  and  `make test`.
# Both create the venv on first use (ROS 2 Jazzy from PyPI wheels, a few minutes) and install the
# package into it; nothing outside this folder is touched.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
JS := $(VENV)/js
SOURCES := $(shell find arm_ftc config launch urdf -type f -name '*.py' -o -name '*.yaml' -o -name '*.urdf' 2>/dev/null)
PARAMS ?= config/example1_proposed.yaml

.PHONY: venv sim reproduce reproduce-urdf reproduce-mujoco test test-slow bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml $(SOURCES)
	$(PYTHON) -c 'import sys; assert sys.version_info[:2] in ((3, 11), (3, 12)), "ROS 2 Jazzy wheels exist for Python 3.11 and 3.12; set PYTHON=python3.12"'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements.txt
	# Not editable: setup.cfg sends scripts to lib/arm_ftc for colcon, which the legacy
	# editable mode would honour; a wheel install puts them in the venv's bin.
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	rm -rf build *.egg-info
	# The checkout's bytecode, which the suite's processes import (PYTHONPATH): where
	# PYTHONDONTWRITEBYTECODE is set, Python would compile it again in each of them.
	$(BIN)/python -m compileall -q arm_ftc
	# numba compiles the core's kernels on first use: once here, into their on-disk cache.
	$(BIN)/python tools/warm_kernels.py
	# ament_flake8 walks the whole checkout for folders to skip; this marker keeps it out of the venv.
	touch $(VENV)/AMENT_IGNORE
	touch $@

# Foxglove's @mcap/core, one more reader of the bags (test/test_bag.py), where npm is.
$(JS)/.installed: test/js/package.json test/js/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
	  mkdir -p $(JS) && cp test/js/package.json test/js/package-lock.json $(JS)/ && \
	  npm ci --prefix $(JS) --no-audit --no-fund --silent && touch $@ || \
	  echo 'npm ci failed: the @mcap/core reader test will be skipped'; \
	else echo 'no npm: the @mcap/core reader test will be skipped'; fi

sim: $(STAMP)
	$(BIN)/arm-ftc sim --params-file $(PARAMS) --overwrite

reproduce: $(STAMP)
	$(BIN)/arm-ftc reproduce --out docs/results
	$(BIN)/python tools/update_readme.py

# Examples 1 and 2 from their URDFs and the six-joint PUMA 560 (model: urdf, Pinocchio).
reproduce-urdf: $(STAMP)
	$(BIN)/arm-ftc reproduce --runs urdf --out docs/results/urdf

# Example 1 on the model plant and on the MuJoCo plant (plant.engine: mujoco), side by side.
reproduce-mujoco: $(STAMP)
	$(BIN)/arm-ftc reproduce --runs mujoco --out docs/results/mujoco

# On pytest-xdist workers, one per core; worksteal evens out the long and the short tests.
# The slowest twenty are listed at the end, to keep the suite within its budget.
test: $(STAMP) $(JS)/.installed
	$(BIN)/python -m pytest -q -n auto --dist worksteal --durations=20 test

# The whole suite with the tests marked `slow` too: the paper's claims over whole long runs.
test-slow: $(STAMP) $(JS)/.installed
	ARM_FTC_SLOW=1 $(BIN)/python -m pytest -q -n auto --dist worksteal --durations=20 test

bench: $(STAMP)
	$(BIN)/arm-ftc bench --json docs/bench.json
	$(BIN)/python tools/update_readme.py

clean:
	rm -rf $(VENV) build install log *.egg-info
