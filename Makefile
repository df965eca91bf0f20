# The two commands of README.md: `make demo` and `make test`. Both run scripts/setup first.
PRESET ?= release
WERROR := $(if $(CI),ON,OFF)
JOBS ?= $(shell nproc)

.PHONY: setup configure build test demo bench clean

setup:
	bash scripts/setup

configure: setup
	cmake --preset $(PRESET) -DANATOMESH_WERROR=$(WERROR)

build: configure
	cmake --build --preset $(PRESET) -j $(JOBS)

test: build
	ctest --preset $(PRESET)

demo: build
	bash scripts/demo build/$(PRESET)/apps/anatomesh/anatomesh demo-output

bench: build
	bash bench/run build/$(PRESET)

clean:
	rm -rf build demo-output
