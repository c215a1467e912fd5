# Two commands on a fresh Debian 12 machine: `make run` and `make test`.
# Each installs what is missing (deploy/setup.sh), builds, then runs.
SHELL := /bin/bash
BUILD ?= build
JOBS ?= $(shell nproc)
PYTEST := .venv/bin/python -m pytest

.PHONY: all setup build test test-cpp test-py test-fuzz run bench fuzz clean

all: build

setup:
	@deploy/setup.sh

build: setup
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release > /dev/null
	@cmake --build $(BUILD) -j $(JOBS)
	@deploy/gen_python.sh

test: build
	@$(MAKE) --no-print-directory test-cpp test-py test-fuzz

test-cpp:
	ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

# Under make test every binary is built, so a test that needs a missing one
# fails instead of skipping (tests/conftest.py, needs_built). The slowest tests
# are listed at the end: the whole of CI must stay under 30 minutes on 2 cores.
test-py:
	SNELL_REQUIRE_BUILT=1 BUILD=$(BUILD) $(PYTEST) tests -q --durations=25

# libFuzzer targets of the parsers of untrusted bytes, each for FUZZ_SECONDS (tests/fuzz/run.sh).
test-fuzz:
	@BUILD=$(BUILD) JOBS=$(JOBS) tests/fuzz/run.sh

run: build
	@deploy/run.sh

bench: build
	@tests/bench/run.sh

# Long fuzzing runs (make test runs each fuzzer briefly): the libFuzzer targets of
# the renderer's parsers, then the HTTP API. FUZZ_S: seconds per fuzzer.
FUZZ_S ?= 600
fuzz: build
	@BUILD=$(BUILD) JOBS=$(JOBS) FUZZ_SECONDS=$(FUZZ_S) tests/fuzz/run.sh
	SNELL_HTTP_FUZZ_S=$(FUZZ_S) $(PYTEST) tests/service/test_http_fuzz.py -q -s

clean:
	rm -rf $(BUILD)
