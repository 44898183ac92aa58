# The kit's two commands: `make run` (the paper's base case end to end, report included) and
# `make test` (the test suite).  Both install the missing Debian packages first.
PY      := /usr/bin/python3
OUT     := results/base
SHELL   := /bin/sh

.PHONY: all deps run test test-fast bench calibrate reproduce screenshot clean

all: run

deps:
	@./tools/install-deps.sh

run: deps
	./shpb run --out $(OUT)/base.h5
	./shpb report $(OUT)/base.h5 --out $(OUT)/report
	@echo "base case: result $(OUT)/base.h5; report: open $(OUT)/report/report.html"

# both cores: pytest-xdist (Debian's python3-pytest-xdist), tests spread per file
test: deps
	$(PY) -m pytest -q -ra -n 2 --dist loadfile tests

# the in-process tier: no engine, no process started, no fuzzing (tests/conftest.py sets the marks)
test-fast: deps
	$(PY) -m pytest -q -ra -m "not engine and not process and not heavy" tests

# the run report as a real browser shows it (Debian's chromium, headless): results/base/report/screenshot.png
screenshot: run
	@command -v chromium >/dev/null || (apt-get install -y -qq --no-install-recommends chromium >&2)
	chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1200,2400 \
	  --screenshot=$(OUT)/report/screenshot.png file://$(abspath $(OUT))/report/report.html 2>/dev/null
	@echo "screenshot: $(OUT)/report/screenshot.png"

# the reproduction study (Table I x readings x 8 seeds + the regime map): regenerates docs/reproduction.md
reproduce: deps
	./shpb reproduce --out results/reproduction

bench: deps
	./shpb bench

calibrate: deps
	./shpb calibrate

clean:
	rm -rf results .pytest_cache
