# launchctl: one-command set-up on a fresh machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow bench notebooks lint clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,bench]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/lvctl study --out study --force

test: $(STAMP)
	$(BIN)/ruff check launchctl
	$(BIN)/mypy launchctl
	$(BIN)/pytest -q -n 2 --dist loadfile

test-slow: $(STAMP)
	$(BIN)/pytest -q -m slow -n 2 --dist loadfile

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# every notebook executed in place, with its outputs, on this venv's python3 kernel; no
# execution-timing metadata, and then (a second pass: nbconvert coalesces before it
# executes) the consecutive printed outputs of a cell in one, however the kernel flushed
# them; the notebooks fix their seeds and print no wall times, so a re-run changes only
# what the code changed
NOTEBOOKS := $(sort $(wildcard notebooks/*.ipynb))
notebooks: $(STAMP)
	$(BIN)/jupyter kernelspec list | grep -q '^ *python3 ' || $(BIN)/python -m ipykernel install --sys-prefix --name python3
	$(BIN)/jupyter nbconvert --to notebook --execute --inplace --ExecutePreprocessor.kernel_name=python3 \
		--ExecutePreprocessor.timeout=600 --ExecutePreprocessor.record_timing=False $(NOTEBOOKS)
	$(BIN)/jupyter nbconvert --to notebook --inplace --coalesce-streams $(NOTEBOOKS)

lint: $(STAMP)
	$(BIN)/ruff check launchctl analyses benchmarks tests

clean:
	rm -rf $(VENV) build *.egg-info
