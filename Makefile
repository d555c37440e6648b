# `make demo` and `make test` work on a fresh clone: they create .venv and install first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)

# Graphs started by make talk to this machine only; each command claims its own domain id.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo test lint bench soak fuzz clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[test,bench,live,sweep,lint]'
	rm -f $(VENV)/.installed-* && touch $@

demo: $(STAMP)
	$(BIN)/pam-arm demo --output bags

test: $(STAMP)
	$(BIN)/python -m pytest

# ruff (pycodestyle, pyflakes, isort, bugbear, pyupgrade, numpy docstrings) and mypy on the
# pure modules; CI runs it before the tests.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

# Every benchmark once; what each prints goes to docs/speed.md with the commit and the load.
bench: $(STAMP)
	$(BIN)/python benchmarks/table.py

soak: $(STAMP)
	$(BIN)/python benchmarks/soak.py

# The fuzz test of the live nodes with a nightly-sized budget (make test tries a few examples).
fuzz: $(STAMP)
	PAM_ARM_FUZZ_EXAMPLES=$${PAM_ARM_FUZZ_EXAMPLES:-300} $(BIN)/python -m pytest -q tests/faults/test_fuzz.py

clean:
	rm -rf $(VENV) build *.egg-info
