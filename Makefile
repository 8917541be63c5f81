# Two entry points on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Small linear-algebra problems run 10-100x slower with OpenBLAS threads on a busy 2-core
# machine; the library and the service use one thread each.
export OPENBLAS_NUM_THREADS ?= 1
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: setup browser run test test-fast lint bench figures clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip 'setuptools>=77'
	$(BIN)/python -m pip install -q -e '.[app,test,bench,figures]'
	touch $@

setup: $(BIN)/.installed

# The page tests drive Debian's Chromium through Playwright (never `playwright install`).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
		echo "installing Debian's chromium for the browser tests"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

# `make run` keeps users' uploads, models and tables in $(DATA) (ignored by git), so the
# checkout stays clean. The first run seeds it with a copy of the bundled samples in
# recordings/ (copied, never moved; a file already in $(DATA) is left alone).
DATA ?= data
SAMPLES := recordings

$(DATA)/.seeded:
	mkdir -p $(DATA)/models
	for f in $(SAMPLES)/*.mcap $(SAMPLES)/*.meta.json $(SAMPLES)/models/*.json; do \
		[ -f "$$f" ] || continue; \
		dest="$(DATA)/$${f#$(SAMPLES)/}"; \
		[ -e "$$dest" ] || cp -p "$$f" "$$dest" || exit 1; \
	done
	touch $@

run: setup $(DATA)/.seeded
	$(BIN)/rpdmp serve --host $(HOST) --port $(PORT) --data $(DATA)

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: lint browser
	$(BIN)/python -m pytest -q

# The tier without the browser and the simulation: the library, the store, MCAP and the API
# (about a minute on 2 cores); `make test` runs everything.
FAST_TESTS := tests/test_dmp.py tests/test_manifolds.py tests/test_oscillator.py \
	tests/test_period.py tests/test_rotations.py tests/test_skill.py tests/test_span.py \
	tests/test_store.py tests/test_store_faults.py tests/test_mcap_io.py tests/test_api.py \
	tests/test_api_auth.py tests/test_security.py tests/test_validation.py \
	tests/test_collaboration.py

test-fast: setup
	$(BIN)/python -m pytest -q $(FAST_TESTS)

bench: setup
	for f in bench/bench_*.py; do $(BIN)/python $$f || exit 1; done

# Regenerates docs/paper.md, docs/paper.json and docs/figures/*.png (the paper's figures).
figures: setup
	$(BIN)/python -m bench.paper_figures --out docs

clean:
	rm -rf $(VENV) build *.egg-info
