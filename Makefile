# The two set-up commands of the README: `make demo` and `make test` (CI runs `make test`).
# Both build .venv from scratch when it is missing. torch comes first, pinned to the CPU wheel,
# so that stable-baselines3's unpinned torch requirement never pulls a multi-GB CUDA build;
# elsewhere: make test TORCH_SPEC="torch --index-url https://download.pytorch.org/whl/cpu"
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin

.PHONY: demo test bench clean

$(BIN)/dije-gym: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip setuptools wheel
	$(BIN)/pip install $(TORCH_SPEC)
	$(BIN)/pip install -e ".[rl,dev,ray]"
	touch $@

demo: $(BIN)/dije-gym
	$(BIN)/dije-gym demo --out outputs

# One worker per logical CPU (at most four), each test file in one worker: the Ray sweeps and the
# vector envs' subprocesses of a file never run beside each other (5-10 min on 2 cores, the
# longer on a fresh clone, whose kernels compile first; 13 in one process).
test: $(BIN)/dije-gym
	$(BIN)/python -m pytest -q -n logical --maxprocesses 4 --dist loadfile

bench: $(BIN)/dije-gym
	$(BIN)/dije-gym bench env

clean:
	rm -rf $(VENV) outputs
