# The two set-up commands of the README: `make demo` and `make test`.
# Each builds its own virtual environment from this project's own files.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test venv clean constraints

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[all,test]'
	@# the 2.3 MB generated dialect: compiled once here, not by every process that imports it
	@# (an editable install compiles nothing; with PYTHONDONTWRITEBYTECODE set, each did: ~0.35 s)
	$(BIN)/python -m compileall -q mavlink_bridge/dialect
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/companion demo --out out/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

# after changing dependencies: re-pin what the tested environment has
constraints: $(STAMP)
	{ echo '# Tested pins (make venv installs with them, so CI tests exactly these).'; \
	  echo "# Deploy: pip install -c constraints.txt '.[mavsdk]'   Regenerate: make constraints"; \
	  $(BIN)/pip freeze --exclude-editable | grep -v '^companion-ar'; } > constraints.txt

clean:
	rm -rf $(VENV) out .pytest_cache
