# Acquisition Lab. The two commands: `make demo` and `make test` (both set up what is missing).
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell cat requirements.txt requirements-dev.txt | sha1sum | cut -c1-12)
OUT    ?= demo-out

.PHONY: setup llvm argyll demo demo-full test test-fast lint format extension bench expectations clean

setup: $(STAMP) llvm argyll

$(STAMP): requirements.txt requirements-dev.txt
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements-dev.txt
	rm -f $(VENV)/.installed-*
	touch $@

llvm:
	@bash tools/ensure_llvm.sh

argyll:
	@bash tools/ensure_argyll.sh

demo: setup
	$(VPY) -m engine demo --out $(OUT)/ --progress bar
	@echo "report: $(OUT)/index.md"

demo-full: setup
	$(VPY) -m engine demo --full --out $(OUT)-full/ --progress bar

lint: $(STAMP)
	$(VPY) -m ruff format --check .
	$(VPY) -m ruff check .

format: $(STAMP)
	$(VPY) -m ruff format .
	$(VPY) -m ruff check --fix .

test: setup lint
	$(VPY) -m pytest

extension: setup
	$(VPY) tools/build_extension.py

bench: setup
	for b in benchmarks/bench_*.py; do $(VPY) $$b || exit 1; done

expectations: setup
	$(VPY) tests/regenerate_expectations.py

clean:
	rm -rf dist build $(OUT) .pytest_cache .ruff_cache
