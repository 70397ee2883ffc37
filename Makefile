# tandem: `make demo` and `make test` set everything up on a fresh Debian 12 machine.
PRESET ?= default
BUILD := build/$(PRESET)
JOBS ?= $(shell nproc)

.PHONY: all deps configure build test demo bench asan format clean

all: build

deps:
	scripts/install-deps

configure: deps
	cmake --preset $(PRESET)

build: configure
	cmake --build $(BUILD) -j $(JOBS)

test: build
	ctest --preset $(PRESET) -j $(JOBS)

demo: build
	scripts/demo $(BUILD) reports/demo

bench: build
	$(BUILD)/bench/tandem_bench
	bench/meanshift_vs_sklearn.sh $(BUILD)

asan:
	$(MAKE) test PRESET=debug-asan

format:
	clang-format -i $$(git ls-files '*.cpp' '*.hpp')

clean:
	rm -rf build
