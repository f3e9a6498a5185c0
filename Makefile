# Diaphane: the two commands of the README's Quick start are `make run` and `make test`.
# Both install missing Debian packages first (idempotently: nothing happens when they
# are present), so they work on a fresh Debian 12 machine.

SHELL := /bin/bash
CARGO ?= cargo
BIN := target/release/diaphane
# Debian packages the build, the renderer and the tests need.
#   mesa-vulkan-drivers + libvulkan1: lavapipe, the Vulkan CPU renderer used when no GPU is present.
#   postgresql-15: server binaries for the store tests' throwaway cluster (initdb, pg_ctl in a
#   temp dir; no system cluster is started or needed).
#   chromium + chromium-driver: the browser test drives Debian's Chromium through WebDriver.
#   python3-pandas: a test loads the exported CSV with pandas' read_csv and checks its dtypes;
#   python3-yaml: a test reads docker-compose.yml (there is no Docker engine to run it).
#   nodejs: `node --test` runs the participant page's module tests (web/tests/).
#   python3-venv: the venv of moto's S3 server (below), which the S3 store's tests start.
DEBIAN_PACKAGES := mesa-vulkan-drivers libvulkan1 postgresql-15 chromium chromium-driver python3-pandas python3-yaml nodejs python3-venv
# moto's S3-protocol server from PyPI, for the stimulus store's S3 tests (the way the
# tests start their own Postgres); installed once into a venv under target/.
MOTO_VENV := target/moto-venv
MOTO_VERSION := 5.2.7
ADDR ?= 127.0.0.1
PORT ?= 8080
DATABASE ?= sqlite://data/diaphane.db

.PHONY: run test deps test-deps install-packages build models gallery demo bench fmt clean

## make run: build, generate models, import and open the demo study, serve it on http://$(ADDR):$(PORT)/s/demo
run: models
	$(BIN) study import studies/demo --skip-existing --database $(DATABASE)
	$(BIN) study set demo --contact "This is a demonstration of Diaphane. In a real study the researcher's name, e-mail and ethics approval go here (dashboard: Settings)." --database $(DATABASE)
	$(BIN) study open demo --database $(DATABASE)
	@echo "The demo study: http://$(ADDR):$(PORT)/s/demo (Ctrl-C to stop)"
	@echo "The dashboard: http://$(ADDR):$(PORT)/admin (first account: $(BIN) admin create --email you@example.org --password-stdin)"
	$(BIN) serve --addr $(ADDR):$(PORT) --database $(DATABASE)

## make test: everything CI checks
test: deps test-deps
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings
	node --test web/tests/
	$(CARGO) test --workspace --locked

deps:
	@# Tests run their own throwaway Postgres; a fresh install must not create and start a
	@# system cluster that would outlive them (postgresql-common reads this before installing).
	@if ! dpkg-query -W -f='$${Status}' postgresql-15 2>/dev/null | grep -q "install ok installed" \
	    && [ ! -e /etc/postgresql-common/createcluster.conf ]; then \
	  sudo=""; [ "$$(id -u)" -ne 0 ] && sudo="sudo"; \
	  $$sudo mkdir -p /etc/postgresql-common; \
	  echo "create_main_cluster = false" | $$sudo tee /etc/postgresql-common/createcluster.conf >/dev/null; \
	fi
	@$(MAKE) --no-print-directory install-packages PACKAGES="$(DEBIAN_PACKAGES)"

## what only the tests need: moto's S3 server (make run does not install it)
test-deps: deps
	@[ -x $(MOTO_VENV)/bin/moto_server ] || { \
	  echo "Installing moto[server]==$(MOTO_VERSION) into $(MOTO_VENV)"; \
	  python3 -m venv $(MOTO_VENV) && $(MOTO_VENV)/bin/pip install -q "moto[server]==$(MOTO_VERSION)"; \
	}

install-packages:
	@missing=""; for p in $(PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "Installing Debian packages:$$missing"; \
	  sudo=""; [ "$$(id -u)" -ne 0 ] && sudo="sudo"; \
	  $$sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$sudo apt-get install -y -qq $$missing; \
	fi

build: deps
	$(CARGO) build --release --locked -p diaphane

models: build
	$(BIN) models build

gallery: models
	$(BIN) gallery --out out/gallery

## make demo: regenerate the committed demo study packages (English, Czech) from their recipes
demo: models
	$(BIN) generate --recipe studies/demo/recipe.json --out studies/demo --force
	$(BIN) generate --recipe studies/demo-cs/recipe.json --out studies/demo-cs --force

## make bench: the benchmarks of docs/benchmarks.md
bench: models
	$(BIN) models build --catalogue models/bench-catalogue.json
	$(BIN) bench render --sizes 512,1024 --repeat 9 --reference
	$(BIN) bench render --sizes 1024 --repeat 5 --models models/gramicidin.obj,models/bunny.obj,models/adr1.obj,models/adk.obj,models/hiv-protease.obj,models/hiv-protease-1m.obj
	$(BIN) bench effects --size 1024 --repeat 7
	scripts/bench-ingest.sh $(BIN) 8 1,100,1000 3
	scripts/bench-http.sh $(BIN) 10 64
	$(BIN) bench analysis --trials 1000000

fmt:
	$(CARGO) fmt --all

clean:
	$(CARGO) clean
	rm -rf out
