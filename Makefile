# Two entry points for a fresh machine: `make demo` and `make test`.
# Both create .venv with Python 3.12 (from pyenv when it is not on PATH) and install the project.
PYTHON312 ?= $(or $(shell command -v python3.12 2>/dev/null | grep -v shims),$(lastword $(sort $(wildcard $(HOME)/.pyenv/versions/3.12*/bin/python3.12))))
VENV := .venv
STAMP := $(VENV)/.installed
# lerobot finds plugins by distribution name (lerobot_policy_* / lerobot_env_*): two shims that import affordhub.
PLUGINS := plugins/lerobot_policy_affordance plugins/lerobot_env_affordhub

.PHONY: demo demo-quick test test-slow lint install bench

install: $(STAMP)

# torchcodec, lerobot's video decoder, loads the system's FFmpeg libraries (4 to 7): installed with Debian's ffmpeg
# package when they are missing and this runs as root with apt-get; otherwise a note says what to install.
FFMPEG_NOTE := note: no FFmpeg libraries found; lerobot's torchcodec video decoding needs them (Debian/Ubuntu: sudo apt-get install ffmpeg)

$(STAMP): pyproject.toml $(foreach p,$(PLUGINS),$(p)/pyproject.toml $(wildcard $(p)/*/*.py))
	@test -n "$(PYTHON312)" || { echo "Python 3.12 not found: install it (pyenv install 3.12) or pass PYTHON312=/path/to/python3.12"; exit 1; }
	@if ! { ldconfig -p || /sbin/ldconfig -p; } 2>/dev/null | grep -q 'libavcodec\.so\.'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ffmpeg; \
	  else echo "$(FFMPEG_NOTE)"; fi; \
	fi
	test -x $(VENV)/bin/python || $(PYTHON312) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -e ".[test]" $(addprefix ./,$(PLUGINS))
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/affordhub demo --out demo_out $(DEMO_ARGS)

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q $(PYTEST_ARGS)

test-slow: $(STAMP)
	$(VENV)/bin/python -m pytest -q -m slow $(PYTEST_ARGS)

# Every benchmark of benchmarks/ at a size of about 15 minutes on 2 cores (benchmarks/run_all.py): writes
# docs/results/benchmarks/<name>.json + .md and prints ratio against target. The GPT-2 peer needs the bench extra.
BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): $(STAMP)
	$(VENV)/bin/python -m pip install -q -e ".[test,bench]"
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/python benchmarks/run_all.py $(BENCH_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
