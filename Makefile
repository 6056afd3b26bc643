# sigqd: make test | make reproduce [PROFILE=quick] [SCHEDULER=tcp://HOST:8786] | make verify
#        | make book [PROFILE=paper] | make e2e | make docs | make bench | make lab | make app
#        | make peers [QUICK=1]
PROFILE ?= paper
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache
# no MPLBACKEND here: it would reach the kernels of `make lab` and hide their figures
# (matplotlib picks Agg by itself without a display; the pipeline's kernels use inline)
LINTED := sigqd_utils tests benchmarks notebooks

.PHONY: venv test lint reproduce verify book e2e chromium docs bench peers lab app clean

venv: $(STAMP)

# Rebuilt whenever environment.txt or pyproject.toml changes: torch first (the CPU
# build), then the rest, then iisignature, whose setup.py needs numpy already
# installed, then this package itself (editable, its dependencies already pinned).
$(STAMP): environment.txt pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; run with PYTHON=/path/to/python3.11"; exit 1; }
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q $$(grep -E '^(torch|setuptools)==' environment.txt)
	grep -vE '^(iisignature)==' environment.txt > $(VENV)/requirements-main.txt
	$(PIP) install -q -r $(VENV)/requirements-main.txt
	$(PIP) install -q --no-build-isolation $$(grep -E '^iisignature==' environment.txt)
	$(PIP) install -q --no-deps --no-build-isolation -e .
	$(PY) -m ipykernel install --sys-prefix --name sigqd --display-name "Python (sigqd)" >/dev/null
	touch $(STAMP)

# the tests on TEST_WORKERS processes (pytest-xdist; this machine's 2 cores), a file's tests
# in one of them; the smoke profile runs once for both (tests/conftest.py: smoke_run)
TEST_WORKERS ?= 2
test: lint
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile tests

lint: $(STAMP)
	$(VENV)/bin/ruff check $(LINTED)

reproduce: $(STAMP)
	$(VENV)/bin/sigqd reproduce --profile $(PROFILE) $(if $(SCHEDULER),--scheduler $(SCHEDULER))

verify: $(STAMP)
	$(VENV)/bin/sigqd verify --profile $(PROFILE)

book: $(STAMP)
	$(VENV)/bin/sigqd book --profile $(PROFILE)

# the browser tests need Chromium: Debian's package (as root; Playwright drives it, no download)
chromium:
	@command -v chromium >/dev/null || apt-get install -y -q chromium >/dev/null

e2e: $(STAMP) chromium
	$(PY) -m pytest -q tests/browser

docs: $(STAMP)
	$(VENV)/bin/sigqd docs

bench: $(STAMP)
	$(PY) benchmarks/engine.py
	$(PY) benchmarks/step_costs.py
	$(PY) benchmarks/signature.py
	$(PY) benchmarks/robustness.py --profile $(PROFILE)
	$(PY) benchmarks/rl.py --profile $(PROFILE)
	$(PY) benchmarks/study.py --profile $(PROFILE)
	$(PY) benchmarks/explorer.py

# The peers (gymnax, QDax, EnvPool, pysiglib, roughpy, esig) in a virtual environment of their own:
# their pins clash with the project's (gymnax needs gymnasium < 1.4). Built like .venv, from
# benchmarks/peers.txt; this package goes in too, so that both sides run in one process tree.
PEERS := .venv-peers
PEERS_PIP := $(PEERS)/bin/python -m pip
PEERS_STAMP := $(PEERS)/.installed

$(PEERS_STAMP): benchmarks/peers.txt pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; run with PYTHON=/path/to/python3.11"; exit 1; }
	rm -rf $(PEERS)
	$(PYTHON) -m venv $(PEERS)
	$(PEERS_PIP) install -q --upgrade pip
	$(PEERS_PIP) install -q $$(grep -E '^(torch|setuptools)==' benchmarks/peers.txt)
	grep -vE '^(iisignature)==' benchmarks/peers.txt > $(PEERS)/requirements-main.txt
	$(PEERS_PIP) install -q -r $(PEERS)/requirements-main.txt
	$(PEERS_PIP) install -q --no-build-isolation $$(grep -E '^iisignature==' benchmarks/peers.txt)
	$(PEERS_PIP) install -q --no-deps --no-build-isolation -e .
	touch $(PEERS_STAMP)

peers: $(PEERS_STAMP)
	$(PEERS)/bin/python benchmarks/peers.py $(if $(QUICK),--quick)

# JupyterLab without its "get notified about Jupyter news?" pop-up: the project's JupyterLab
# (the venv's) has news and update checks preset off (overrides.json), as the browser tests
LAB_OVERRIDES = $(VENV)/share/jupyter/lab/settings/overrides.json
lab: $(STAMP)
	@mkdir -p $(dir $(LAB_OVERRIDES))
	@echo '{"@jupyterlab/apputils-extension:notification": {"fetchNews": "false", "checkForUpdates": false}}' > $(LAB_OVERRIDES)
	$(VENV)/bin/jupyter lab notebooks --LabApp.news_url=None \
	  --LabApp.check_for_updates_class=jupyterlab.handlers.announcements.NeverCheckForUpdate \
	  $(if $(filter 0,$(shell id -u)),--allow-root)

# the explorer as a page of its own (Voila), on http://localhost:8866/
app: $(STAMP)
	$(VENV)/bin/voila notebooks/explore.ipynb --no-browser --port=8866 --Voila.ip=127.0.0.1

clean:
	rm -rf $(VENV) $(PEERS) .numba_cache
