# Two commands do all set-up on a fresh machine with Python 3.11 and make:
#   make demo   create .venv, install sgdn with the sim extra, run the demo on synthetic scenes
#   make test   install sgdn with every extra and the test tools (and Chromium for the browser
#               tests) into .venv, lint, run the whole suite
# Both install with -c constraints.txt: the torch and torchvision releases this project tests.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
# an install is redone when pyproject.toml or constraints.txt changes
INPUTS := pyproject.toml constraints.txt
HASH := $(shell cat $(INPUTS) | cksum | cut -d' ' -f1)
DEMO_STAMP := $(VENV)/.installed-sim-$(HASH)
DEV_STAMP := $(VENV)/.installed-dev-$(HASH)
DEMO_OUT ?= demo_out

# $(call install,EXTRAS,STAMP): pip install the editable sgdn with EXTRAS; stamps of other
# versions of the inputs go
define install
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[$(1)]"
	find $(VENV) -maxdepth 1 -name '.installed-*' ! -name '*-$(HASH)' -delete
	touch $(2)
endef

.PHONY: demo test lint format install browser clean

$(DEMO_STAMP): $(INPUTS)
	$(call install,sim,$@)

$(DEV_STAMP): $(INPUTS)
	$(call install,dev,$@)

install: $(DEV_STAMP)

# an install for the tests has the sim extra too
demo: $(if $(wildcard $(DEV_STAMP)),$(DEV_STAMP),$(DEMO_STAMP))
	$(BIN)/sgdn demo --out $(DEMO_OUT)

lint: $(DEV_STAMP)
	$(BIN)/ruff check src tests benchmarks scripts
	$(BIN)/ruff format --check src tests benchmarks scripts

format: $(DEV_STAMP)
	$(BIN)/ruff format src tests benchmarks scripts
	$(BIN)/ruff check --fix src tests benchmarks scripts

browser:
	@bash scripts/install-chromium.sh

test: $(DEV_STAMP) lint browser
	$(BIN)/python -m pytest -q --durations=25; rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache .ruff_cache
