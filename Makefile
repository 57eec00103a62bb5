# Two entry points for a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# constraints.txt pins every package to the versions the project is tested with;
# the warm-up fills numba's cache so that the first command does not compile.
$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q -c constraints.txt --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[test,dask]"
	$(BIN)/vsprite warmup   # compile the numba kernels once, into their cache
	touch $(STAMP)

.PHONY: demo test bench browser-deps data
demo: $(STAMP)
	$(BIN)/vsprite demo -o demo

browser-deps:
	@command -v chromium >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq chromium)

test: $(STAMP) browser-deps
	$(BIN)/python -m pytest -q -n auto --dist loadfile tests; rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

bench: $(STAMP)
	$(BIN)/python -m benchmarks

# The sample clips of the tests and benchmarks (../shared/data; DATA=... elsewhere),
# from their upstream sources: two byte-for-byte copies checked by data.sha256,
# two clips converted to FFV1 and checked by the SHA-256 of their decoded frames.
DATA ?= ../shared/data
data: $(STAMP)
	$(BIN)/python tools/get_data.py $(DATA)
	cd $(DATA) && sha256sum -c $(CURDIR)/data.sha256
