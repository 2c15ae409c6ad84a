# wmr-drive: the two set-up commands are `make run` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
# The pure core: no I/O, no clock. mypy --strict runs on exactly these files.
CORE := wmr_drive/core

.PHONY: venv run test lint typecheck clean paper acceptance fast lock

LOCK := requirements.lock

# Exactly the versions of requirements.lock, hashes checked (wmr_drive/tools/lockfile.py); then the
# project itself, editable, without dependencies and with the locked build backend (no isolation:
# an isolated build would fetch whatever setuptools is newest).
venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

# Re-resolve requirements.lock from pyproject.toml with uv (needs the package index): after a
# change of dependencies in pyproject.toml, or to take new releases on purpose; then `make test`.
lock: venv
	$(BIN)/python -m wmr_drive.tools.lockfile write --lock $(LOCK)

# The paper's diagonal: (0, 0) -> (10, 10) at 0.1 m/s.
DIAGONAL := {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}

run: venv
	$(BIN)/wmr-drive run --config config/sim.yaml --trajectory '$(DIAGONAL)'

paper: venv
	$(BIN)/wmr-drive paper --out paper

# lint-imports: the layer contracts of pyproject.toml (docs/architecture.md). --no-cache: the
# graph builds in well under a second and a cache folder would land in the work tree.
lint: venv
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache --no-logo

typecheck: venv
	$(BIN)/mypy $(CORE)
	$(BIN)/mypy wmr_drive drivers sim_bus

# Two phases: everything that does not depend on the wall clock under pytest-xdist (TEST_WORKERS
# processes), then the `realtime` tests (tests/conftest.py) one at a time, so that a busy
# neighbour never stretches their deadlines. -m replaces the addopts selection of pyproject.toml,
# hence DEFAULT_MARKS repeats it (the long suites stay behind their markers).
TEST_WORKERS ?= 2
DEFAULT_MARKS := not soak and not fuzz_long and not calibration_long and not compiled and not acceptance
test: venv lint typecheck
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal -m "$(DEFAULT_MARKS) and not realtime"
	$(BIN)/python -m pytest -q -p no:xdist -m "$(DEFAULT_MARKS) and realtime"

# The long acceptance runs of issue 16 (whole trajectories through the full stack, ~1 min).
acceptance: venv
	WMR_DRIVE_ACCEPTANCE=1 $(BIN)/python -m pytest -q -m acceptance tests/integration

# Opt-in: a copy of the packages with the hot path compiled by mypyc, in build/compiled/
# (about 3 min; docs/performance.md). Run it as build/compiled/wmr-drive ...
fast: venv
	$(BIN)/python -m wmr_drive.tools.compiled_build --out build/compiled

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache

# --- make install: deploy on a robot (docs/deploy.md) --------------------------------------
# `make install` as root installs for real; `make install DESTDIR=/tmp/stage` stages for a
# package (paths inside the venv are rewritten to the final location). PREFIX picks where the
# command link, units, sysusers and networkd files go (/usr/local: all in systemd's search path).
PREFIX ?= /usr/local
# The service user must be able to run the venv's interpreter and ProtectHome= hides /root and
# /home: build the venv from the system Python, not a pyenv or user-local one.
INSTALL_PYTHON ?= /usr/bin/python3
INSTALL_VENV ?= /opt/wmr-drive/venv
SYSCONFDIR ?= /etc
UNITDIR ?= $(PREFIX)/lib/systemd/system
SYSUSERSDIR ?= $(PREFIX)/lib/sysusers.d
NETWORKDIR ?= $(PREFIX)/lib/systemd/network
DOCDIR ?= $(PREFIX)/share/doc/wmr-drive
PIP_INSTALL_ARGS ?=
STAGED_VENV = $(DESTDIR)$(INSTALL_VENV)

# FAST=1: also the C extensions of `make fast` (built here, by the development venv, for the same
# Python version as INSTALL_PYTHON), beside the installed sources.
.PHONY: install
install: $(if $(FAST),fast)
	test -x $(STAGED_VENV)/bin/python || $(INSTALL_PYTHON) -m venv $(STAGED_VENV)
# The runtime and build sections of the lock (everything before its test section), then the
# project without dependencies; then the installed versions are checked against the lock.
	sed '/^# --- section: test/,$$d' $(LOCK) > $(STAGED_VENV)/runtime.lock
	$(STAGED_VENV)/bin/python -m pip install --quiet --no-compile --require-hashes --no-deps \
		$(PIP_INSTALL_ARGS) -r $(STAGED_VENV)/runtime.lock
	$(STAGED_VENV)/bin/python -m pip install --quiet --no-compile --upgrade --no-deps --no-build-isolation \
		$(PIP_INSTALL_ARGS) .
	$(STAGED_VENV)/bin/python -m wmr_drive.tools.lockfile check --lock $(STAGED_VENV)/runtime.lock
# Extensions of an earlier FAST=1 install would shadow the sources just installed: always drop them.
	find $(STAGED_VENV)/lib -path '*/site-packages/*' \( -path '*/site-packages/wmr_drive/*' \
		-o -path '*/site-packages/drivers/*' -o -path '*/site-packages/sim_bus/*' -o -name '*__mypyc.*' \) \
		-name '*.so' -delete
	$(if $(FAST),$(BIN)/python -m wmr_drive.tools.compiled_build --out build/compiled --install-into $(STAGED_VENV))
# Staged: scripts' #! lines, activate and pyvenv.cfg name the staging path; point them home.
	$(if $(DESTDIR),grep -rlIF '$(STAGED_VENV)' $(STAGED_VENV)/bin $(STAGED_VENV)/pyvenv.cfg \
		| xargs -r sed -i 's|$(STAGED_VENV)|$(INSTALL_VENV)|g')
	$(STAGED_VENV)/bin/python -m compileall -q -f $(if $(DESTDIR),-s '$(DESTDIR)' -p /) $(STAGED_VENV)/lib
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(UNITDIR) $(DESTDIR)$(SYSUSERSDIR) \
		$(DESTDIR)$(NETWORKDIR) $(DESTDIR)$(DOCDIR) $(DESTDIR)$(SYSCONFDIR)/wmr-drive
	ln -sfn $(INSTALL_VENV)/bin/wmr-drive $(DESTDIR)$(PREFIX)/bin/wmr-drive
	sed -e 's|/opt/wmr-drive/venv|$(INSTALL_VENV)|g' -e 's|/etc/wmr-drive|$(SYSCONFDIR)/wmr-drive|g' \
		-e 's|/usr/local/share/doc/wmr-drive|$(DOCDIR)|g' systemd/wmr-drive@.service \
		> $(DESTDIR)$(UNITDIR)/wmr-drive@.service
	chmod 0644 $(DESTDIR)$(UNITDIR)/wmr-drive@.service
	install -m 0644 systemd/slcand@.service $(DESTDIR)$(UNITDIR)/slcand@.service
	install -m 0644 systemd/wmr-drive.sysusers $(DESTDIR)$(SYSUSERSDIR)/wmr-drive.conf
	install -m 0644 systemd/80-can0.network $(DESTDIR)$(NETWORKDIR)/80-can0.network
	install -m 0644 systemd/wmr-drive@.service.d/can0.conf.example docs/deploy.md $(DESTDIR)$(DOCDIR)/
# The example config, if present; an edited copy on the robot is never overwritten.
	if [ -f config/odrive-can0.yaml ] && [ ! -e $(DESTDIR)$(SYSCONFDIR)/wmr-drive/odrive-can0.yaml ]; then \
		install -m 0644 config/odrive-can0.yaml $(DESTDIR)$(SYSCONFDIR)/wmr-drive/odrive-can0.yaml; fi
