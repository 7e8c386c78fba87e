# Each target bootstraps .venv on a fresh machine (Python 3.11 + pip only).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo demo-distributed kinematics-demo test lint bench profile reproduce report graphviz browser clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[dev,rl]'
	$(PY) -m continuum_drake.pcc.compiled
	@touch $(STAMP)

# Install a Debian package when its program is missing and we are root; otherwise say how.
# $(call debian_package,program,package,what it is for)
define debian_package
	@if ! command -v $(1) >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian's $(2) ($(3))"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(2) >/dev/null; \
	  else \
	    echo "'$(1)' is missing: run 'sudo apt-get install $(2)' ($(3): skipped until then)"; \
	  fi; \
	fi
endef

# pydot renders block diagrams with Graphviz's `dot` (Debian package `graphviz`).
graphviz:
	$(call debian_package,dot,graphviz,block-diagram SVGs)

# The reproduction report is checked in headless Chromium (Debian package `chromium`).
browser:
	$(call debian_package,chromium,chromium,the report's headless-browser test)

# The project's main job: bilateral teleoperation with the Houston-Clemson delay (2.4).
demo: $(STAMP) graphviz
	$(PY) diagrams/teleoperation.py unknown_obstacle --delay 0.1

# The same experiment as two real-time programs over LCM (loopback, ttl=0): the slave in the
# background, the master in the foreground; summaries in out/distributed/.
demo-distributed: $(STAMP)
	@mkdir -p out/distributed
	@test -n "$$CONTINUUM_DRAKE_KEY$$CONTINUUM_DRAKE_KEY_FILE" || echo "(demo: a throwaway shared key; set CONTINUUM_DRAKE_KEY for your own)"
	CONTINUUM_DRAKE_KEY=$${CONTINUUM_DRAKE_KEY:-demo-key-$$$$-$$(date +%s)} sh -c '\
	  $(VENV)/bin/continuum-drake slave --delay 0.1 --summary out/distributed/slave.json > out/distributed/slave.out 2>&1 & \
	  $(VENV)/bin/continuum-drake master --delay 0.1 --summary out/distributed/master.json; \
	  status=$$?; wait; exit $$status'

kinematics-demo: $(STAMP) graphviz
	$(PY) diagrams/kinematics_demo.py

# Both tiers: the fast tests and the ones marked slow (scripts, notebooks, browser).
test: $(STAMP) graphviz browser
	$(PY) -m pytest -q -m "slow or not slow" --durations=25

# ruff: lint (pycodestyle, pyflakes, import order; 100-character lines) and format, as configured
# in pyproject.toml. CI runs it before the tests.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(STAMP) graphviz
	$(PY) -m continuum_drake.tools.bench

# Where a diagrams/ run spends its time: out/profile/<script>.html (pyinstrument's call tree and
# timeline), .txt and _functions.md. EXPERIMENT is the script and its arguments.
EXPERIMENT ?= teleoperation.py unknown_obstacle --delay 0.1 --duration 6 --no-html --svg ''
profile: $(STAMP) graphviz
	$(PY) -m continuum_drake.tools.profile --out out/profile diagrams/$(EXPERIMENT)

# Every diagrams/ script at full length (about 1.5 hours on 2 cores), then out/report/index.html.
reproduce: $(STAMP) graphviz
	$(PY) diagrams/reproduce.py

# Only rebuild out/report/index.html from whatever out/ holds.
report: $(STAMP)
	$(PY) -m continuum_drake.tools.report

clean:
	rm -rf out $(VENV)
