# strapcal: the two commands that matter are `make demo` and `make test`.
# Both install what is missing (Debian packages, via scripts/setup.sh), configure and build.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: all setup configure build demo test bench install clean sanitize

all: build

setup:
	@scripts/setup.sh

$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS)

configure: setup $(BUILD)/CMakeCache.txt

build: configure
	cmake --build $(BUILD) -j $(JOBS)
	@echo "strapcal CLI: $(BUILD)/strapcal"

demo: build
	$(BUILD)/strapcal demo --out out/demo

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

bench: build
	@for b in $(BUILD)/bench/*_benchmark; do echo "== $$b"; $$b; done
	@for s in bench/*.sh; do [ -f "$$s" ] && echo "== $$s" && bash $$s $(BUILD); done; true

# AddressSanitizer + UndefinedBehaviorSanitizer build and tests, with clang-19.
sanitize:
	@scripts/setup.sh --ci
	CC=clang-19 CXX=clang++-19 cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DSTRAPCAL_SANITIZE=ON -DSTRAPCAL_BUILD_BENCH=OFF
	cmake --build build-asan -j $(JOBS)
	cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  STRAPCAL_SANITIZED=1 ctest --output-on-failure -j $(JOBS)

install: build
	cmake --install $(BUILD)

clean:
	rm -rf $(BUILD) build-asan
