# strapcal: the two commands that matter are `make demo` and `make test` (`./make.sh demo` and
# `./make.sh test` on a machine without make). Both install what is missing (Debian packages, via
# scripts/setup.sh), configure and build.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: all setup configure build demo test test-long mutate bench install clean sanitize tsan fuzz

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

# Every test (ctest), then a summary: how many passed, failed and were skipped, and why each
# skipped test was skipped (a test whose tool is missing, e.g. Chromium, skips itself).
test: build
	@rm -f $(abspath $(BUILD))/ctest-junit.xml
	@rc=0; cd $(BUILD) && ctest --output-on-failure -j $(JOBS) --output-junit $(abspath $(BUILD))/ctest-junit.xml \
	  || rc=$$?; sh $(CURDIR)/scripts/test-summary.sh $(abspath $(BUILD))/ctest-junit.xml; exit $$rc

# The Monte Carlo checks of every reported sigma and the CLI truth loop with many
# trials and seeds (docs/testing.md): outside `make test`, which runs them short.
MC_TRIALS ?= 2000
TRUTH_SEEDS ?= 20
test-long: build
	cd $(BUILD) && STRAPCAL_MC_TRIALS=$(MC_TRIALS) STRAPCAL_TRUTH_SEEDS=$(TRUTH_SEEDS) TMPDIR=$(abspath $(BUILD))/test_tmp \
	  tests/strapcal_tests --gtest_filter='SigmaMonteCarlo.*:TruthLoop.*:MeanCovariance.*:CorrelatedSigma.*:RotationIntegration.GSensitivitySigmaMatchesTheScatterOverManySeeds:RotationIntegration.GSensitivityChi2AndSigmaMatchTheirTheoryOnHandMadeRests'

# Mutation testing (outside CI): the mutants of tests/mutants.json applied one by one to a copy
# of the tree in build-mutate/, rebuilt with ccache, each against its tests (docs/testing.md).
# MUTATE_ARGS="--only ID,ID" runs some of them.
mutate:
	/usr/bin/python3 scripts/mutate.py --jobs $(JOBS) $(MUTATE_ARGS)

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

# ThreadSanitizer, clang-19: the multi-threaded code (Allan deviation, the batch pool, the reader's parallel parse)
# through its tests and the `strapcal allan` CLI they run.
tsan:
	@scripts/setup.sh --ci
	CC=clang-19 CXX=clang++-19 cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DSTRAPCAL_TSAN=ON -DSTRAPCAL_BUILD_BENCH=OFF
	cmake --build build-tsan -j $(JOBS) --target strapcal_cli strapcal_allan_tests
	TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1" STRAPCAL_SANITIZED=1 \
	  build-tsan/tests/strapcal_allan_tests --gtest_filter='Allan*:Batch*:Reader.*Threads*:Reader.ReadsInBlocks*:RotationIntegration.*Threads*:ParallelFor.*:StaticDetectorStreaming.*:RestNoise.FittedNoiseTerms*:RestNoise.EachTermComes*:RotationIntegration.Xsens*:RotationIntegration.ResidualsBefore*'

# libFuzzer targets (fuzz/), clang-19 with ASan + UBSan, each run for FUZZ_SECONDS
# from its committed seeds (fuzz/corpus/<target>/); new inputs go to build-fuzz/corpus/.
# A crash leaves build-fuzz/artifacts/<target>-crash-* and fails the target.
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?= imu_csv table imu_tk session imu_model procedure calibration field_stream manifest
fuzz:
	@scripts/setup.sh --ci
	CC=clang-19 CXX=clang++-19 cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DSTRAPCAL_FUZZ=ON -DSTRAPCAL_BUILD_TESTS=OFF -DSTRAPCAL_BUILD_BENCH=OFF
	cmake --build build-fuzz -j $(JOBS) $(foreach t,$(FUZZ_TARGETS),--target fuzz_$(t))
	@mkdir -p build-fuzz/artifacts
	@for t in $(FUZZ_TARGETS); do \
	  mkdir -p build-fuzz/corpus/$$t; \
	  echo "== fuzz_$$t for $(FUZZ_SECONDS) s"; \
	  UBSAN_OPTIONS=print_stacktrace=1 build-fuzz/fuzz/fuzz_$$t -max_total_time=$(FUZZ_SECONDS) -timeout=10 \
	    -max_len=16384 -print_final_stats=1 -artifact_prefix=build-fuzz/artifacts/$$t- \
	    build-fuzz/corpus/$$t fuzz/corpus/$$t >build-fuzz/fuzz_$$t.log 2>&1 \
	    || { tail -n 60 build-fuzz/fuzz_$$t.log; echo "fuzz_$$t: FAILED, see build-fuzz/artifacts/"; exit 1; }; \
	  grep -E '^(Done|stat::number_of_executed_units)' build-fuzz/fuzz_$$t.log | sed "s/^/fuzz_$$t: /"; \
	done

install: build
	cmake --install $(BUILD)

clean:
	rm -rf $(BUILD) build-asan build-tsan build-fuzz build-mutate
