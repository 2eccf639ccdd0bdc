# Acquisition Lab. The two commands: `make demo` and `make test` (both set up what is missing).
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell cat requirements.txt requirements-dev.txt | sha1sum | cut -c1-12)
OUT    ?= demo-out

.PHONY: setup llvm argyll demo demo-full test test-fast test-blender-4.2 lint format extension bench expectations clean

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

# The Blender tests against the oldest Blender the extension supports (bpy 4.2.0 as a module,
# in its own venv: the main one pins bpy 5.0.1). Not part of `make test` (a 400 MB download).
VENV42 ?= .venv-bpy42
test-blender-4.2: setup
	test -x $(VENV42)/bin/python || $(PYTHON) -m venv $(VENV42)
	$(VENV42)/bin/python -m pip install --quiet bpy==4.2.0 -r requirements.txt pytest==9.2.0
	$(VENV42)/bin/python -m pytest -p no:cacheprovider tests/test_blender_*.py

extension: setup
	$(VPY) tools/build_extension.py

bench: setup
	for b in benchmarks/bench_*.py; do $(VPY) $$b || exit 1; done

expectations: setup
	$(VPY) tests/regenerate_expectations.py

clean:
	rm -rf dist build $(OUT) .pytest_cache .ruff_cache
