# bvhd - a network animation server.
#
#   make          build build/bvhd and build/bvhd-server, the daemon it runs (optimised)
#   make test     build everything with AddressSanitizer + UBSan and run every test
#   make bench    build optimised benchmarks and run them on the shared clips
#   make tsan     build build/tsan/bvhd and bvhd-server under ThreadSanitizer
#   make race-test  the race scenario under TSan and ASan (make test runs it too)
#   make clean    remove build/
#   make install  install bvhd, bvhd-server, the viewer, default config, default clip and
#                 systemd unit (PREFIX, SYSCONFDIR, LOCALSTATEDIR, DESTDIR below)
#   make uninstall  remove them again (an operator's changed config or clips stay)
#
# Libraries come from pkg-config. tools/deps.sh checks what the build (and,
# for make test, the tests) need and installs what is missing with apt-get
# when run as root, or prints the sudo command to run.

CC      ?= cc
BUILD   := build
# make V=1 shows the full compiler lines
Q       := $(if $(V),,@)
PKGS    := libmicrohttpd jansson libwebsockets liblo liburing

WARN    := -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -Wall -Wextra -Werror
OPT     := -O2 -g
SAN     := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined
# make tsan: the daemon under ThreadSanitizer (docs/RELIABILITY.md)
TSAN    := -O1 -g -fno-omit-frame-pointer -fsanitize=thread

CORE_SRC := $(wildcard src/core/*.c)
API_SRC  := $(wildcard src/api/*.c)
SERVER_SRC := $(wildcard src/server/*.c)
CLI_SRC  := $(wildcard src/cli/*.c)
UNIT_SRC := $(wildcard tests/unit/test_*.c)
API_TEST_SRC := $(wildcard tests/api/test_*.c)

# Shared motion-capture corpus, beside the project folder. Tests skip what
# needs it when it is absent, except under CI=true, where absence fails.
BVHD_SHARED_BVH ?= $(abspath $(CURDIR)/../shared/bvh)
export BVHD_SHARED_BVH

# ---- run the daemon on the default config (config/bvhd.json) ---------------------
run: $(BUILD)/bvhd
	$(BUILD)/bvhd serve --config config/bvhd.json

.PHONY: run fuzz fuzz-smoke tsan race-test all test unit-test api-test e2e-test dtoa-long bench clean deps test-deps install uninstall FORCE
.DEFAULT_GOAL := all
# keep the objects of test binaries between runs
.SECONDARY:

all: $(BUILD)/bvhd

# ---- dependency check ------------------------------------------------------
# Run on every make: a few local checks (no apt-get, no network) when all is
# present. `deps` is what the build needs, `test-deps` adds what the tests
# need (tools/deps.sh says what it installs, or the sudo command to run).
deps:
	@tools/deps.sh
test-deps: deps
	@tools/deps.sh test

PKG_CFLAGS = $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS   = $(shell pkg-config --libs $(PKGS) 2>/dev/null)
CMOCKA_CFLAGS = $(shell pkg-config --cflags cmocka 2>/dev/null)
CMOCKA_LIBS   = $(shell pkg-config --libs cmocka 2>/dev/null)

# ---- object rules: one tree per flavour (rel = optimised, san = sanitized)
# FILE_CFLAGS: flags of one source file (set per object below)
$(BUILD)/rel/%.o: %.c | deps
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CC      $<")
	$(Q)$(CC) $(WARN) $(OPT) $(FILE_CFLAGS) $(PKG_CFLAGS) -Isrc -MMD -MP -c $< -o $@
$(BUILD)/san/%.o: %.c | test-deps
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CC san  $<")
	$(Q)$(CC) $(WARN) $(SAN) $(FILE_CFLAGS) $(PKG_CFLAGS) $(CMOCKA_CFLAGS) -Isrc -MMD -MP -c $< -o $@

rel_objs = $(patsubst %.c,$(BUILD)/rel/%.o,$(1))
san_objs = $(patsubst %.c,$(BUILD)/san/%.o,$(1))
tsan_objs = $(patsubst %.c,$(BUILD)/tsan/%.o,$(1))

# ik_ccd.c: the short solve's FMA instance (solve_short_fma, taken where the
# CPU has FMA) is there for its fused multiply-adds, and -std=c11 turns
# contraction off; at -O1 (the sanitizer build) GCC also needs
# -fexpensive-optimizations to form them, so that the unit tests test
# fused arithmetic. The rest of the file is built for the baseline target,
# which has no FMA to contract into (clang: ik_ccd.c has no FMA instance).
# -fno-math-errno: sqrt() is one instruction, with no errno branch (nothing
# in the file reads errno). -fschedule-insns -fsched-pressure: GCC orders
# the sweep's instructions before it allocates registers too (x86-64 turns
# that pass off by default), bounded by register pressure, so the
# AVX-512 instance's 32 registers hold independent work beside each
# square root's latency: 0.92x the time of a solve (0.913-0.916x in
# alternated runs), the same results to the bit (instructions move, no
# arithmetic changes); the AVX2 instance's time does not change (1.002x),
# the portable one's was measured once (0.97x).
CC_IS_GCC := $(shell $(CC) -v 2>&1 | grep -q '^gcc version' && echo yes)
$(call rel_objs,src/core/ik_ccd.c) $(call san_objs,src/core/ik_ccd.c) $(call tsan_objs,src/core/ik_ccd.c): \
    FILE_CFLAGS := $(if $(CC_IS_GCC),-ffp-contract=fast -fexpensive-optimizations -fschedule-insns -fsched-pressure) -fno-math-errno
$(BUILD)/tsan/%.o: %.c | deps
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CC tsan $<")
	$(Q)$(CC) $(WARN) $(TSAN) $(FILE_CFLAGS) $(PKG_CFLAGS) -Isrc -MMD -MP -c $< -o $@

# ---- the programs ------------------------------------------------------------
# bvhd, the command, links jansson and liblo only; `bvhd serve` execs
# bvhd-server, the daemon, from the same directory (src/cli/serve_launch.c):
# libmicrohttpd, libwebsockets and the 14 libraries they bring (GnuTLS,
# OpenSSL, ...) took 10 ms to load, a third of a `bvhd fk` of the longest clip.
SERVE_ONLY_SRC := src/cli/cmd_serve.c src/cli/server_main.c
BVHD_SRC   := $(CORE_SRC) $(API_SRC) $(filter-out $(SERVE_ONLY_SRC),$(CLI_SRC)) \
              src/server/files.c src/server/vmc.c
SERVER_BIN_SRC := $(CORE_SRC) $(API_SRC) $(SERVER_SRC) $(SERVE_ONLY_SRC) src/cli/cli.c
CLI_LIBS   = $(shell pkg-config --libs jansson liblo 2>/dev/null)

$(BUILD)/bvhd: $(call rel_objs,$(BVHD_SRC)) | $(BUILD)/bvhd-server
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(OPT) $^ $(CLI_LIBS) -lpthread -lm -o $@
$(BUILD)/bvhd-server: $(call rel_objs,$(SERVER_BIN_SRC))
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(OPT) $^ $(PKG_LIBS) -lpthread -lm -o $@

$(BUILD)/san/bvhd: $(call san_objs,$(BVHD_SRC)) | $(BUILD)/san/bvhd-server
	@$(if $(Q),echo "  LD san  $@")
	$(Q)$(CC) $(SAN) $^ $(CLI_LIBS) -lpthread -lm -o $@
$(BUILD)/san/bvhd-server: $(call san_objs,$(SERVER_BIN_SRC))
	@$(if $(Q),echo "  LD san  $@")
	$(Q)$(CC) $(SAN) $^ $(PKG_LIBS) -lpthread -lm -o $@

# the daemon under ThreadSanitizer: tests/e2e/race.test.mjs runs it (BVHD_TSAN_BIN)
$(BUILD)/tsan/bvhd: $(call tsan_objs,$(BVHD_SRC)) | $(BUILD)/tsan/bvhd-server
	@$(if $(Q),echo "  LD tsan $@")
	$(Q)$(CC) $(TSAN) $^ $(CLI_LIBS) -lpthread -lm -o $@
$(BUILD)/tsan/bvhd-server: $(call tsan_objs,$(SERVER_BIN_SRC))
	@$(if $(Q),echo "  LD tsan $@")
	$(Q)$(CC) $(TSAN) $^ $(PKG_LIBS) -lpthread -lm -o $@

tsan: $(BUILD)/tsan/bvhd

# ---- unit tests of the core: cmocka, libc and libm only ------------------------
UNIT_BINS := $(patsubst tests/unit/%.c,$(BUILD)/san/tests/unit/%,$(UNIT_SRC))
$(BUILD)/san/tests/unit/%: $(BUILD)/san/tests/unit/%.o $(BUILD)/san/tests/unit/support.o $(call san_objs,$(CORE_SRC))
	@$(if $(Q),echo "  LD san  $@")
	$(Q)$(CC) $(SAN) $^ $(CMOCKA_LIBS) -lm -o $@

# Tests of the API layer and the server's handlers and stream sessions,
# without sockets: everything but the libmicrohttpd and libwebsockets glue.
# realloc is wrapped so a test can make one fail (tests/api/support.c).
API_TEST_BINS := $(patsubst tests/api/%.c,$(BUILD)/san/tests/api/%,$(API_TEST_SRC))
API_TEST_BINS := $(filter-out $(BUILD)/san/tests/api/support,$(API_TEST_BINS))
SOCKETLESS_SRC := $(filter-out src/server/http.c src/server/stream.c,$(SERVER_SRC))
$(BUILD)/san/tests/api/%: $(BUILD)/san/tests/api/%.o $(BUILD)/san/tests/api/support.o $(call san_objs,$(CORE_SRC) $(API_SRC) $(SOCKETLESS_SRC))
	@$(if $(Q),echo "  LD san  $@")
	$(Q)$(CC) $(SAN) -Wl,--wrap=realloc $^ $(CMOCKA_LIBS) $(PKG_LIBS) -lpthread -lm -o $@

# The fuzz harnesses replayed on their seeds and found inputs: the keyframe
# harness includes src/cli/cmd_keyframes.c, which needs cli.c.
$(BUILD)/san/tests/api/test_fuzz_replay: $(BUILD)/san/tests/api/test_fuzz_replay.o $(BUILD)/san/tests/api/support.o $(call san_objs,$(CORE_SRC) $(API_SRC) $(SOCKETLESS_SRC) src/cli/cli.c)
	@$(if $(Q),echo "  LD san  $@")
	$(Q)$(CC) $(SAN) -Wl,--wrap=realloc $^ $(CMOCKA_LIBS) $(PKG_LIBS) -lpthread -lm -o $@

# The support file is shared by unit tests, it is not a test itself.
$(BUILD)/san/tests/unit/support.o: tests/unit/support.c tests/unit/support.h | test-deps
	@mkdir -p $(dir $@)
	$(CC) $(WARN) $(SAN) $(CMOCKA_CFLAGS) -Isrc -c $< -o $@

UNIT_BINS := $(filter-out $(BUILD)/san/tests/unit/support,$(UNIT_BINS))

export ASAN_OPTIONS := detect_leaks=1:abort_on_error=0:halt_on_error=1
export UBSAN_OPTIONS := halt_on_error=1:print_stacktrace=1

unit-test: test-deps $(UNIT_BINS) $(API_TEST_BINS)
	@set -e; for t in $(UNIT_BINS) $(API_TEST_BINS); do echo "== $$t"; $$t; done

# The number formatter against printf on 50 times the default run's values
# (a few minutes; make unit-test runs the default).
dtoa-long: test-deps $(BUILD)/san/tests/api/test_dtoa
	BVHD_DTOA_SCALE=50 $(BUILD)/san/tests/api/test_dtoa

# The race scenario (tests/e2e/race.test.mjs, docs/RELIABILITY.md) runs
# alone, after the other files: its load would disturb their timing.
RACE_TEST = BVHD_RACE=1 BVHD_BIN=$(abspath $(BUILD)/san/bvhd) \
	    BVHD_TSAN_BIN=$(abspath $(BUILD)/tsan/bvhd) node --test tests/e2e/race.test.mjs

e2e-test: test-deps $(BUILD)/san/bvhd $(BUILD)/tsan/bvhd $(BUILD)/bvhd
	BVHD_BIN=$(abspath $(BUILD)/san/bvhd) BVHD_RELEASE_BIN=$(abspath $(BUILD)/bvhd) node --test tests/e2e/
	$(RACE_TEST)

race-test: test-deps $(BUILD)/san/bvhd $(BUILD)/tsan/bvhd
	$(RACE_TEST)

test: unit-test fuzz-smoke e2e-test

# ---- benchmarks ----------------------------------------------------------------
$(BUILD)/bench/bench_core: bench/bench_core.c $(call rel_objs,$(CORE_SRC))
	@mkdir -p $(dir $@)
	$(CC) $(WARN) $(OPT) -Isrc $^ -lm -o $@

$(BUILD)/bench/bench_ik: bench/bench_ik.c $(call rel_objs,$(CORE_SRC))
	@mkdir -p $(dir $@)
	$(CC) $(WARN) $(OPT) -Isrc $^ -lm -o $@

# the stream benchmark's load client (raw epoll engine, or libwebsockets' client API)
$(BUILD)/bench/bench_stream_client: bench/bench_stream_client.c bench/bench_stream_raw.c \
                                     bench/bench_stream_client.h | deps
	@mkdir -p $(dir $@)
	$(CC) $(WARN) $(OPT) $(filter %.c,$^) $(PKG_CFLAGS) $(PKG_LIBS) -lpthread -lm -o $@

# the kernel's own cost of a stream frame here: bare send()s over loopback (bench_stream.sh's floor)
$(BUILD)/bench/bench_send_floor: bench/bench_send_floor.c
	@mkdir -p $(dir $@)
	$(CC) $(WARN) $(OPT) $< -lpthread -o $@

$(BUILD)/bench/bench_peers: bench/bench_peers.c $(call rel_objs,$(CORE_SRC))
	@mkdir -p $(dir $@)
	$(CC) $(WARN) $(OPT) -Isrc $^ -lm -o $@

# make bench: every comparison of issue 12 in one run, one summary table (medians of
# alternating rounds, bvhd beside three.js, numpy/scipy, nginx and the strtod reader).
# Knobs: BENCH_ROUNDS (3), BENCH_QUICK=1 (a short run); docs/BENCHMARKS.md.
# tools/bench_deps.sh installs the peers it lacks (apt-get as root; npm ci).
bench: $(BUILD)/bench/bench_core $(BUILD)/bench/bench_ik $(BUILD)/bench/bench_peers $(BUILD)/bench/bench_stream_client $(BUILD)/bench/bench_send_floor $(BUILD)/bvhd
	@tools/bench_deps.sh
	node bench/bench_summary.mjs

# ---- install -------------------------------------------------------------------
# Conventional places (GNU names); DESTDIR is prepended to every path that is
# written, never to a path compiled into the binary or written into a file.
#   $(BINDIR)/bvhd                 the program
#   $(BINDIR)/bvhd-server          the daemon, which `bvhd serve` runs
#   $(WEBDIR)/                     the viewer (web/)
#   $(CONFIG_FILE)                 the default config; an existing one is kept
#   $(CLIPSDIR)/walk.bvh           the default clip; an existing one is kept
#   $(UNITDIR)/bvhd.service        the systemd unit (config/bvhd.service)
# The installed daemon is built with those paths compiled in
# (build/inst/bvhd-server: src/server/config.c gets -DBVHD_INSTALLED_*), so an
# installed `bvhd serve` started anywhere without flags reads $(CONFIG_FILE),
# whose web_dir and clips_dir name $(WEBDIR) and $(CLIPSDIR). build/bvhd-server
# knows no installed paths: in a checkout everything is relative to the
# working directory, as before. The unit's StateDirectory=bvhd means
# /var/lib/bvhd: keep LOCALSTATEDIR=/var when the unit is used.
# `make uninstall` removes the program, the viewer and the unit, and the
# config and clip only while they are byte-identical to what install put;
# anything else in $(CLIPSDIR) (uploads) and a changed config stay, with a
# message, and so do the directories that still hold them.
PREFIX        ?= /usr/local
BINDIR        ?= $(PREFIX)/bin
DATADIR       ?= $(PREFIX)/share
SYSCONFDIR    ?= /etc
LOCALSTATEDIR ?= /var
UNITDIR       ?= $(PREFIX)/lib/systemd/system
WEBDIR        := $(DATADIR)/bvhd/web
CONFIG_FILE   := $(SYSCONFDIR)/bvhd/bvhd.json
CLIPSDIR      := $(LOCALSTATEDIR)/lib/bvhd/clips
INSTALL       ?= install
INSTALL_DEFS  := -DBVHD_INSTALLED_CONFIG='"$(CONFIG_FILE)"' -DBVHD_INSTALLED_WEB='"$(WEBDIR)"' \
                 -DBVHD_INSTALLED_CLIPS='"$(CLIPSDIR)"'
WEB_FILES     := $(shell cd web 2>/dev/null && find . -type f | sed 's|^\./||' | sort)

# build/inst/paths changes only when the paths do, so a changed PREFIX
# rebuilds what depends on them and an unchanged one rebuilds nothing.
$(BUILD)/inst/paths: FORCE
	@mkdir -p $(dir $@)
	@echo 'config=$(CONFIG_FILE) web=$(WEBDIR) clips=$(CLIPSDIR) bin=$(BINDIR)' > $@.new
	@if cmp -s $@.new $@; then rm -f $@.new; else mv $@.new $@; fi

$(BUILD)/inst/config.o: src/server/config.c $(BUILD)/inst/paths | deps
	@$(if $(Q),echo "  CC inst $<")
	$(Q)$(CC) $(WARN) $(OPT) $(PKG_CFLAGS) $(INSTALL_DEFS) -Isrc -MMD -MP -c $< -o $@

$(BUILD)/inst/bvhd-server: $(filter-out $(BUILD)/rel/src/server/config.o,$(call rel_objs,$(SERVER_BIN_SRC))) $(BUILD)/inst/config.o
	@$(if $(Q),echo "  LD inst $@")
	$(Q)$(CC) $(OPT) $^ $(PKG_LIBS) -lpthread -lm -o $@

# The config and the unit, with the installed paths written in. Each sed
# edit is checked, so a reworded line in the source fails here, not later.
$(BUILD)/inst/bvhd.json: config/bvhd.json $(BUILD)/inst/paths
	sed -e 's|^\(  "clips_dir": \)"clips",$$|\1"$(CLIPSDIR)",|' \
	    -e 's|^\(  "web_dir": \)"web",$$|\1"$(WEBDIR)",|' $< > $@.new
	grep -qF '"clips_dir": "$(CLIPSDIR)",' $@.new && grep -qF '"web_dir": "$(WEBDIR)",' $@.new
	mv $@.new $@

$(BUILD)/inst/bvhd.service: config/bvhd.service $(BUILD)/inst/paths
	sed -e 's|/usr/local/bin/bvhd|$(BINDIR)/bvhd|g' -e 's|/etc/bvhd/|$(SYSCONFDIR)/bvhd/|g' $< > $@.new
	grep -qxF 'ExecStart=$(BINDIR)/bvhd serve --config $(CONFIG_FILE)' $@.new
	mv $@.new $@

install: $(BUILD)/bvhd $(BUILD)/inst/bvhd-server $(BUILD)/inst/bvhd.json $(BUILD)/inst/bvhd.service
	$(INSTALL) -d '$(DESTDIR)$(BINDIR)' '$(DESTDIR)$(WEBDIR)' '$(DESTDIR)$(SYSCONFDIR)/bvhd' \
	    '$(DESTDIR)$(CLIPSDIR)' '$(DESTDIR)$(UNITDIR)'
	$(INSTALL) -m 755 $(BUILD)/bvhd '$(DESTDIR)$(BINDIR)/bvhd'
	$(INSTALL) -m 755 $(BUILD)/inst/bvhd-server '$(DESTDIR)$(BINDIR)/bvhd-server'
	@set -e; for f in $(WEB_FILES); do \
	    $(INSTALL) -D -m 644 "web/$$f" '$(DESTDIR)$(WEBDIR)/'"$$f"; done
	@echo "  installed web/ in $(DESTDIR)$(WEBDIR)"
	$(INSTALL) -m 644 $(BUILD)/inst/bvhd.service '$(DESTDIR)$(UNITDIR)/bvhd.service'
	@if [ -e '$(DESTDIR)$(CONFIG_FILE)' ]; then \
	    echo "  kept the existing $(DESTDIR)$(CONFIG_FILE) (the new default: $(BUILD)/inst/bvhd.json)"; \
	else $(INSTALL) -m 644 $(BUILD)/inst/bvhd.json '$(DESTDIR)$(CONFIG_FILE)'; \
	    echo "  installed $(DESTDIR)$(CONFIG_FILE)"; fi
	@if [ -e '$(DESTDIR)$(CLIPSDIR)/walk.bvh' ]; then \
	    echo "  kept the existing $(DESTDIR)$(CLIPSDIR)/walk.bvh"; \
	else $(INSTALL) -m 644 clips/walk.bvh '$(DESTDIR)$(CLIPSDIR)/walk.bvh'; \
	    echo "  installed $(DESTDIR)$(CLIPSDIR)/walk.bvh"; fi

# Removes what install put; a file the operator changed stays, and so does a
# directory that still holds something.
uninstall: $(BUILD)/inst/bvhd.json
	rm -f '$(DESTDIR)$(BINDIR)/bvhd' '$(DESTDIR)$(BINDIR)/bvhd-server' '$(DESTDIR)$(UNITDIR)/bvhd.service'
	@set -e; for f in $(WEB_FILES); do rm -f '$(DESTDIR)$(WEBDIR)/'"$$f"; done
	@if [ -d '$(DESTDIR)$(WEBDIR)' ]; then \
	    find '$(DESTDIR)$(WEBDIR)' -depth -type d -empty -delete; fi
	@echo "  removed $(DESTDIR)$(WEBDIR)"
	@if cmp -s $(BUILD)/inst/bvhd.json '$(DESTDIR)$(CONFIG_FILE)'; then \
	    rm -f '$(DESTDIR)$(CONFIG_FILE)'; echo "  removed $(DESTDIR)$(CONFIG_FILE)"; \
	elif [ -e '$(DESTDIR)$(CONFIG_FILE)' ]; then \
	    echo "  kept $(DESTDIR)$(CONFIG_FILE): it differs from the installed default"; fi
	@if cmp -s clips/walk.bvh '$(DESTDIR)$(CLIPSDIR)/walk.bvh'; then \
	    rm -f '$(DESTDIR)$(CLIPSDIR)/walk.bvh'; echo "  removed $(DESTDIR)$(CLIPSDIR)/walk.bvh"; \
	elif [ -e '$(DESTDIR)$(CLIPSDIR)/walk.bvh' ]; then \
	    echo "  kept $(DESTDIR)$(CLIPSDIR)/walk.bvh: it differs from the installed clip"; fi
	@for d in '$(DESTDIR)$(DATADIR)/bvhd' '$(DESTDIR)$(SYSCONFDIR)/bvhd' \
	    '$(DESTDIR)$(CLIPSDIR)' '$(DESTDIR)$(LOCALSTATEDIR)/lib/bvhd'; do \
	    if [ -d "$$d" ]; then rmdir "$$d" 2>/dev/null || echo "  kept $$d: not empty"; fi; done

# ---- fuzzing: clang + libFuzzer + ASan + UBSan ------------------------------------
# One harness per decoder (tests/fuzz/*.c, each says what its input is):
#   bvh_parse  the BVH parser            request   query strings, POST /ik and
#   config     the config loader                   retarget bodies, stream messages
#   keyframes  the keyframe spec decoder session   the stream protocol, sequences of
#                                                  messages, clip replacements between
# Seeds: tests/fuzz/corpus/NAME/ (committed); what a run adds goes to
# build/fuzz/corpus/NAME/, crashes to build/fuzz/crash-NAME-*. Every crash
# found is kept in tests/data/fuzz/NAME/ and replayed, with the seeds, by
# tests/api/test_fuzz_replay.c under make unit-test (gcc, ASan + UBSan).
#   make fuzz         each harness for FUZZ_SECONDS (60)
#   make fuzz-smoke   each for FUZZ_SMOKE_SECONDS (12; 30 under CI=true): part of make test
# The objects are built with -Wall -Wextra but without -Werror: clang's
# warnings differ from gcc's, and the gcc build already enforces them.
FUZZ_CC      ?= clang
FUZZ_SECONDS ?= 60
FUZZ_SMOKE_SECONDS ?= $(if $(filter true,$(CI)),30,12)
FUZZ_NAMES   := bvh_parse request config keyframes session
FUZZ_CFLAGS  := -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -Wall -Wextra \
                -g -O1 -fno-omit-frame-pointer -fsanitize=address,undefined \
                -fno-sanitize-recover=undefined
FUZZ_BINS    := $(patsubst %,$(BUILD)/fuzz/fuzz_%,$(FUZZ_NAMES))
FUZZ_RUN_OPTIONS := -timeout=20 -rss_limit_mb=2048 -print_final_stats=1
# sequences of the session harness reach their length (4096) at once

fuzz_objs = $(patsubst %.c,$(BUILD)/fuzz/obj/%.o,$(1))
$(BUILD)/fuzz/obj/%.o: %.c | test-deps
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CC fuzz $<")
	$(Q)$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer-no-link $(PKG_CFLAGS) -Isrc -Itests/fuzz \
	    -MMD -MP -c $< -o $@

FUZZ_SERVER_SRC := $(CORE_SRC) $(API_SRC) $(SOCKETLESS_SRC)
$(BUILD)/fuzz/fuzz_bvh_parse: $(call fuzz_objs,tests/fuzz/fuzz_bvh_parse.c $(CORE_SRC))
$(BUILD)/fuzz/fuzz_request: $(call fuzz_objs,tests/fuzz/fuzz_request.c $(CORE_SRC) $(API_SRC))
$(BUILD)/fuzz/fuzz_config: $(call fuzz_objs,tests/fuzz/fuzz_config.c $(FUZZ_SERVER_SRC))
$(BUILD)/fuzz/fuzz_session: $(call fuzz_objs,tests/fuzz/fuzz_session.c $(FUZZ_SERVER_SRC))
$(BUILD)/fuzz/fuzz_keyframes: $(call fuzz_objs,tests/fuzz/fuzz_keyframes.c src/cli/cli.c $(FUZZ_SERVER_SRC))
$(FUZZ_BINS):
	@$(if $(Q),echo "  LD fuzz $@")
	$(Q)$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer $^ $(PKG_LIBS) -lpthread -lm -o $@

# run_fuzzers SECONDS: each harness in turn; fails on a crash, a leak, a
# timeout or a failed check (the input is in build/fuzz/crash-NAME-*);
# the run's log is build/fuzz/fuzz_NAME.log
run_fuzzers = @set -e; for name in $(FUZZ_NAMES); do \
	mkdir -p $(BUILD)/fuzz/corpus/$$name; \
	case $$name in session) len="-max_len=4096 -len_control=0";; *) len=-max_len=65536;; esac; \
	extra=""; [ -d tests/data/fuzz/$$name ] && extra=tests/data/fuzz/$$name; \
	[ $$name = bvh_parse ] && extra="$$extra tests/data/malformed"; \
	echo "== fuzz_$$name for $(1) s"; \
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 $(BUILD)/fuzz/fuzz_$$name \
	    $(FUZZ_RUN_OPTIONS) $$len -max_total_time=$(1) -close_fd_mask=1 \
	    -artifact_prefix=$(BUILD)/fuzz/crash-$$name- $(BUILD)/fuzz/corpus/$$name \
	    tests/fuzz/corpus/$$name $$extra > $(BUILD)/fuzz/fuzz_$$name.log 2>&1 || \
	    { tail -n 60 $(BUILD)/fuzz/fuzz_$$name.log; \
	      echo "fuzz_$$name failed: the input is $(BUILD)/fuzz/crash-$$name-*"; exit 1; }; \
	grep -a -e 'DONE' -e 'average_exec_per_sec' $(BUILD)/fuzz/fuzz_$$name.log; \
	done

fuzz: $(FUZZ_BINS)
	$(call run_fuzzers,$(FUZZ_SECONDS))

fuzz-smoke: $(FUZZ_BINS)
	$(call run_fuzzers,$(FUZZ_SMOKE_SECONDS))

clean:
	rm -rf $(BUILD)

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
