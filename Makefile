# Two commands do everything: `make demo` and `make test`. Both create .venv and
# install what is missing; `make setup` does only the install.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
REQS := requirements.txt requirements-ros.txt requirements-dev.txt setup.py setup.cfg

.PHONY: setup demo test bench colcon-check clean

setup: $(STAMP)

$(STAMP): $(REQS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-ros.txt -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: setup
	$(VENV)/bin/reforce demo --out out/demo

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q tests

bench: setup
	$(PY) bench/datagen.py

clean:
	rm -rf build install log out .pytest_cache
