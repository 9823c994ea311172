# Two entry points for a fresh machine: `make serve` (set up, then run the server)
# and `make test` (set up, then lint, format check and the whole test suite, in parallel).
# `make test-fast` is the inner loop: no servers, no browser, no slow runs (tests/README.md).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CONSTRAINTS := .ci/constraints.txt

$(STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c $(CONSTRAINTS) -e ".[test,cluster]"
	touch $(STAMP)

# The tested versions (.ci/constraints.txt), resolved afresh in a scratch venv from pyproject.toml's
# ranges; run `make test` on the result before committing it.
LOCK_VENV := $(or $(TMPDIR),/tmp)/racelab-constraints-venv
constraints:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/pip install -q --upgrade pip
	$(LOCK_VENV)/bin/pip install -q ".[test,cluster,mutation]"
	head -n 3 $(CONSTRAINTS) > $(CONSTRAINTS).new
	$(LOCK_VENV)/bin/pip freeze --exclude-editable | grep -v -i '^racelab' >> $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	rm -rf $(LOCK_VENV)

.PHONY: setup serve test test-fast lint chromium study bench pinned mutation mutation-results constraints
setup: $(STAMP)

serve: $(STAMP)
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy $(BIN)/racelab serve

chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -q && apt-get install -y -q chromium; \
	  else sudo apt-get update -q && sudo apt-get install -y -q chromium; fi; }

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# pytest-xdist workers, one per core (WORKERS=N for another count). Tests that share a module's or
# the session's fixture stay on one worker (--dist loadgroup, tests/support/markers.py); the rest
# spread one by one.
WORKERS ?= auto
PYTEST := SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy $(BIN)/python -m pytest -q

test: $(STAMP) chromium lint
	$(PYTEST) -n $(WORKERS) --dist loadgroup

test-fast: $(STAMP)
	$(PYTEST) -n $(WORKERS) --dist loadgroup -m "not server and not browser and not slow"

study: $(STAMP)
	$(BIN)/racelab study --trials 200 --workers 2 --seed 0 --out results.json

bench: $(STAMP)
	$(BIN)/racelab bench

# The pinned regression table (tests/race/pinned_outcomes.json): rewrite it after a decided change
# of results, and commit it with that change (tests/race/test_pinned.py fails on any other change).
pinned: $(STAMP)
	$(BIN)/python -m tests.race.pinned --write

# Mutation testing (mutmut 3, configured in pyproject.toml), not part of `make test`: long and
# CPU-heavy, so it runs niced. MUTANTS selects mutant names (globs), e.g.
#   make mutation MUTANTS='controllers.belief.* controllers.mixing.*'
# and an empty MUTANTS runs every module of the configured scope. `make mutation-results` lists
# the survivors; `.venv/bin/mutmut show NAME` shows one.
MUTANTS ?= controllers.ego.* controllers.safety.* controllers.belief.* controllers.mixing.* controllers.levelk.* app.race.trial.* app.race.world.* app.server.plans.* app.race.trace.* app.race.sweep.x_format_table* app.race.sweep.x_fallback_lines*
mutation: $(STAMP)
	$(BIN)/pip install -q -c $(CONSTRAINTS) -e ".[test,mutation]"
	rm -rf mutants
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy nice -n 19 $(BIN)/mutmut run $(foreach m,$(MUTANTS),"$(m)")

mutation-results: $(STAMP)
	$(BIN)/mutmut results
