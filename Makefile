# cagebind — GNU Make build.
#   make                  build everything into build/$(config)
#   make test             build and run all tests (summary line at the end)
#   make check            quick tier: the unit tests only (no daemon, no big fixtures)
#   make sanitize         the same tests under ASan + UBSan (build/sanitize)
#   make tsan             API and harmonic tests under ThreadSanitizer (build/tsan)
#   make alloc-fail       engine calls with the n-th allocation failing (build/sanitize)
#   make schemathesis     the API fuzzed from docs/openapi.yaml against a real daemon
#                         (schemathesis from scripts/deps.sh --test)
#   make blender-addon    the Blender add-on, build/cagebind-blender.zip (client/blender)
#   make browser          the web viewer in headless Chromium (tests/browser/)
#   make ui-screenshot    regenerates docs/ui.png, the README's screenshot
#   make docker-test      docker/Dockerfile built with podman on a debootstrapped base,
#                         its daemon smoke-tested under chroot (root; scripts/deps.sh --test)
#   make compile_commands.json   the compilation database for clangd / clang-tidy
#   make bench            build and run the benchmarks (prints tables)
#   make loadtest         64 connections against a real cagebindd for
#                         LOADTEST_SECONDS (default 60): req/s, p50/p99 per
#                         route, errors, RSS; /livez with 2,000 idle connections
#   make fuzz             build the libFuzzer targets (clang)
#   make install          the library (.so and .a), header, pkg-config file,
#                         binaries and man pages under $(DESTDIR)$(PREFIX)
#                         (PREFIX=/usr/local); make uninstall removes them
# config = release (default) | debug | sanitize | tsan;  WERROR=1 turns warnings into errors.

config ?= release
BUILD  ?= build/$(config)
CC     ?= cc

WARN    := -Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes \
           -Wno-unused-parameter -Wformat=2 -Wvla
CSTD    := -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE
OPT_release  := -O2 -g -DNDEBUG
OPT_debug    := -O0 -g
OPT_sanitize := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined \
                -fno-sanitize-recover=undefined
OPT_tsan     := -O1 -g -fno-omit-frame-pointer -fsanitize=thread
OPT := $(OPT_$(config))
ifeq ($(OPT),)
$(error unknown config '$(config)': use release, debug, sanitize or tsan)
endif
ifeq ($(WERROR),1)
WARN += -Werror
endif

CPPFLAGS += -Ilib/include -Ilib -Itests/support -I$(BUILD)/gen -DCL_TARGET_OPENCL_VERSION=120
CFLAGS   += $(CSTD) $(WARN) $(OPT) -pthread -MMD -MP
LDFLAGS  += $(filter -fsanitize=%,$(OPT)) -pthread

LIBS_ENGINE := -lOpenCL -lopenblas -ljansson -lcrypto -lpng -ljpeg -lm
LIBS_SERVER := -lmicrohttpd -lsqlite3 -lzstd -lz $(LIBS_ENGINE)
LIBS_CLIENT := -lcurl $(LIBS_ENGINE)

LIB_SRC     := $(wildcard lib/core/*.c lib/io/*.c lib/geom/*.c lib/coords/*.c lib/plane/*.c lib/cl/*.c lib/methods/*.c)
KERNELS     := $(sort $(wildcard kernels/*.cl))
CLIENT_SRC  := $(wildcard client/*.c)
SERVER_SRC  := $(wildcard server/*.c)
SUPPORT_SRC := $(wildcard tests/support/*.c)
TEST_SRC    := $(wildcard tests/test_*.c)
BENCH_SRC   := $(wildcard bench/*.c)

LIB_OBJ     := $(LIB_SRC:%.c=$(BUILD)/%.o) $(BUILD)/gen/kernels.o
CLIENT_OBJ  := $(CLIENT_SRC:%.c=$(BUILD)/%.o)
SERVER_OBJ  := $(SERVER_SRC:%.c=$(BUILD)/%.o) $(if $(SERVER_SRC),$(BUILD)/gen/ui_files.o)
SUPPORT_OBJ := $(SUPPORT_SRC:%.c=$(BUILD)/%.o)
TEST_BIN    := $(TEST_SRC:tests/%.c=$(BUILD)/tests/%)
BENCH_BIN   := $(BENCH_SRC:bench/%.c=$(BUILD)/bench/%)

# The release is CB_VERSION in the public header (what `cagebind version`
# prints); the soname carries its first number.
VERSION   := $(shell sed -n 's/^.define CB_VERSION "\([0-9.]*\)".*/\1/p' lib/include/cagebind.h)
SOVERSION := $(firstword $(subst ., ,$(VERSION)))
ifeq ($(SOVERSION),)
$(error no CB_VERSION "N.M.P" in lib/include/cagebind.h)
endif

# One object tree serves both libraries: position-independent, and with
# hidden visibility, so that the shared library exports what the public
# header declares (its declarations are marked default) and nothing else.
# Debian's compiler makes position-independent executables anyway, so
# -fPIC costs the static users nothing measurable.
LIB_CFLAGS := -fPIC -fvisibility=hidden

LIBA    := $(BUILD)/libcagebind.a
SONAME  := libcagebind.so.$(SOVERSION)
LIBSO   := $(BUILD)/libcagebind.so.$(VERSION)
LIBSO_LINKS := $(BUILD)/$(SONAME) $(BUILD)/libcagebind.so
# Man pages: docs/man/*.[18] with the release and date filled in.
MAN_SRC   := $(wildcard docs/man/*.[0-9])
MAN_PAGES := $(MAN_SRC:docs/man/%=$(BUILD)/man/%)
CLIENT  := $(BUILD)/cagebind
SERVER  := $(if $(SERVER_SRC),$(BUILD)/cagebindd)

# V=1 shows the full commands.
Q := $(if $(filter 1,$(V)),,@)

.PHONY: loadtest install uninstall all test check sanitize tsan alloc-fail schemathesis browser ui-screenshot docker-test bench fuzz clean print-compile-commands compile_commands.json
.SECONDARY:
LOADTEST := $(BUILD)/bench/load/loadtest
all: $(LIBA) $(LIBSO) $(LIBSO_LINKS) $(CLIENT) $(SERVER) $(TEST_BIN) $(BENCH_BIN) $(MAN_PAGES) \
     $(LOADTEST)

$(LIB_OBJ): CFLAGS += $(LIB_CFLAGS)
# Objects built with other flags (an older tree) are built again.
$(LIB_OBJ): $(BUILD)/lib-cflags
$(BUILD)/lib-cflags: FORCE
	@mkdir -p $(@D)
	@echo '$(LIB_CFLAGS)' | cmp -s - $@ || echo '$(LIB_CFLAGS)' >$@
.PHONY: FORCE

$(BUILD)/%.o: %.c
	@mkdir -p $(@D)
	@$(if $(Q),echo "  CC      $<")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

# Kernel sources are embedded into the library at build time.
$(BUILD)/tools/embed: lib/tools/embed.c
	@mkdir -p $(@D)
	$(CC) -std=c11 -O1 -Wall -Wextra $< -o $@

$(BUILD)/gen/kernels.c: $(KERNELS) $(BUILD)/tools/embed
	@mkdir -p $(@D)
	$(BUILD)/tools/embed $@ $(KERNELS)

$(BUILD)/gen/kernels.o: $(BUILD)/gen/kernels.c
	$(CC) $(CPPFLAGS) $(CSTD) $(OPT) $(LIB_CFLAGS) -c $< -o $@

# The web viewer (server/ui/) and three.js r111 from Debian's libjs-three
# are embedded into the daemon at build time (docs/ui.md).
THREE_DIR ?= /usr/share/javascript/three
UI_SRC    := $(sort $(wildcard server/ui/*.html server/ui/*.js server/ui/*.css))
UI_THREE  := $(THREE_DIR)/three.min.js $(THREE_DIR)/examples/js/controls/OrbitControls.js
$(BUILD)/tools/embed_files: lib/tools/embed_files.c
	@mkdir -p $(@D)
	$(CC) -std=c11 -O1 -Wall -Wextra $< -o $@

$(BUILD)/gen/ui_files.c: $(UI_SRC) $(BUILD)/tools/embed_files
	@mkdir -p $(@D)
	@for f in $(UI_THREE); do [ -f $$f ] || { echo "missing $$f: install libjs-three (scripts/deps.sh) or set THREE_DIR" >&2; exit 1; }; done
	$(Q)$(BUILD)/tools/embed_files $@ $(foreach f,$(UI_SRC),$(notdir $(f))=$(f)) \
	  $(foreach f,$(UI_THREE),$(notdir $(f))=$(f))

$(BUILD)/gen/ui_files.o: $(BUILD)/gen/ui_files.c
	$(Q)$(CC) $(CPPFLAGS) -Iserver $(CSTD) $(OPT) -c $< -o $@

$(LIBA): $(LIB_OBJ)
	@rm -f $@
	$(Q)ar rcs $@ $^

# The shared library links its dependencies itself (-z defs: none left
# unresolved), so a program needs -lcagebind alone. A sanitized one leaves
# the sanitizer's runtime to the program (clang does not link it into a
# shared library).
$(LIBSO): $(LIB_OBJ)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) -shared -Wl,-soname,$(SONAME) $(if $(filter -fsanitize=%,$(OPT)),,-Wl,-z,defs) \
	  $(LDFLAGS) $^ $(LIBS_ENGINE) -o $@
$(LIBSO_LINKS): $(LIBSO)
	$(Q)ln -sf $(if $(filter %.so,$@),$(SONAME),$(notdir $<)) $@

$(CLIENT): $(CLIENT_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $(CLIENT_OBJ) $(LIBA) $(LIBS_CLIENT) -o $@

ifneq ($(SERVER),)
$(SERVER): $(SERVER_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $(SERVER_OBJ) $(LIBA) $(LIBS_SERVER) -o $@
endif

# Server sources other than main.c, for API tests that link them.
SERVER_LIB_OBJ := $(filter-out $(BUILD)/server/main.o,$(SERVER_OBJ))

# API tests (tests/test_api*.c) also link the daemon's objects and their
# harness (tests/api/: a daemon on a free port, requests, fixture uploads).
API_SUPPORT_OBJ := $(patsubst %.c,$(BUILD)/%.o,$(wildcard tests/api/*.c))
API_TEST_BIN := $(filter $(BUILD)/tests/test_api%,$(TEST_BIN))
$(API_TEST_BIN): $(BUILD)/tests/%: $(BUILD)/tests/%.o $(API_SUPPORT_OBJ) $(SUPPORT_OBJ) $(SERVER_LIB_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $< $(API_SUPPORT_OBJ) $(SUPPORT_OBJ) $(SERVER_LIB_OBJ) $(LIBA) -lcmocka -lcurl $(LIBS_SERVER) -o $@

# HTTP benchmarks (bench/bench_http*.c) link the daemon's objects too.
HTTP_BENCH_BIN := $(filter $(BUILD)/bench/bench_http%,$(BENCH_BIN))
$(HTTP_BENCH_BIN): $(BUILD)/bench/%: $(BUILD)/bench/%.o $(SUPPORT_OBJ) $(SERVER_LIB_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $< $(SUPPORT_OBJ) $(SERVER_LIB_OBJ) $(LIBA) -lcurl $(LIBS_SERVER) -o $@

$(BUILD)/tests/%: $(BUILD)/tests/%.o $(SUPPORT_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $< $(SUPPORT_OBJ) $(LIBA) -lcmocka $(LIBS_ENGINE) -o $@

# bench_bind's roofline probes the host's FMA throughput in plain C: each
# ISA's loop is compiled with that ISA's flags alone and picked by cpuid.
HOST_FMA_OBJ := $(BUILD)/bench/host/fma_host.o
ifneq ($(filter x86_64 i%86,$(shell uname -m)),)
HOST_FMA_OBJ += $(BUILD)/bench/host/fma_avx2.o $(BUILD)/bench/host/fma_avx512.o
$(BUILD)/bench/host/fma_avx2.o: CFLAGS += -mavx2 -mfma
$(BUILD)/bench/host/fma_avx512.o: CFLAGS += -mavx512f
endif
$(BUILD)/bench/bench_bind.o: CPPFLAGS += -Ibench
$(BUILD)/bench/bench_bind: $(BUILD)/bench/bench_bind.o $(HOST_FMA_OBJ) $(SUPPORT_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $< $(HOST_FMA_OBJ) $(SUPPORT_OBJ) $(LIBA) $(LIBS_ENGINE) -o $@

$(BUILD)/bench/%: $(BUILD)/bench/%.o $(SUPPORT_OBJ) $(LIBA)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $< $(SUPPORT_OBJ) $(LIBA) $(LIBS_ENGINE) -o $@

test: all
	@bash tests/run.sh $(BUILD)

# Quick tier: the cmocka unit tests, without the daemon (test_api*) or the
# CLI scripts; under 30 s. Prints its duration.
UNIT_TEST_BIN := $(filter-out $(API_TEST_BIN),$(TEST_BIN))
check: $(UNIT_TEST_BIN)
	@start=$$(date +%s); bash tests/run.sh $(BUILD) $(notdir $(UNIT_TEST_BIN)) || exit 1; \
	  echo "check: $$(( $$(date +%s) - start )) s"

sanitize:
	@$(MAKE) --no-print-directory config=sanitize test

# ThreadSanitizer: the API tests (the daemon's request and job threads), the
# harmonic tests (the CPU solver's worker threads), the winding tests
# (threaded classification), the OpenCL and imvc tests (PoCL's threads) and
# the warp tests (its coordinate and raster threads).
# Suppressions for PoCL, its LLVM and OpenBLAS only: tests/tsan.supp. OpenBLAS runs on one
# thread: its pool hands buffers to its workers through spin-waits in code
# TSan does not instrument, so every threaded BLAS call would be reported
# as a race on our buffers (dscal_k against the caller's memset).
TSAN_TESTS := $(filter build/tsan/tests/test_api% build/tsan/tests/test_harmonic \
                build/tsan/tests/test_winding build/tsan/tests/test_cl build/tsan/tests/test_imvc \
                build/tsan/tests/test_warp,\
                $(TEST_SRC:tests/%.c=build/tsan/tests/%))
tsan:
	@$(MAKE) --no-print-directory config=tsan $(TSAN_TESTS)
	@OPENBLAS_NUM_THREADS=1 bash tests/run.sh build/tsan $(notdir $(TSAN_TESTS))

# Allocation-failure sweep: engine calls with the n-th allocation failing
# (tests/alloc/), under ASan + UBSan. The shim wraps malloc, calloc, realloc
# and free for the statically linked objects only (libcagebind.a, the
# support code and the sweep), so PoCL, OpenBLAS and libc keep their
# allocator; jansson is routed through it by json_set_alloc_funcs.
ALLOC_WRAP := -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free
ALLOC_OBJ  := $(patsubst %.c,$(BUILD)/%.o,$(wildcard tests/alloc/*.c))
$(BUILD)/alloc/alloc_sweep: $(ALLOC_OBJ) $(SUPPORT_OBJ) $(LIBA)
	@mkdir -p $(@D)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $(ALLOC_WRAP) $(ALLOC_OBJ) $(SUPPORT_OBJ) $(LIBA) $(LIBS_ENGINE) -o $@
alloc-fail:
	@$(MAKE) --no-print-directory config=sanitize build/sanitize/alloc/alloc_sweep
	@LSAN_OPTIONS=suppressions=tests/lsan.supp:print_suppressions=0 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  build/sanitize/alloc/alloc_sweep $(ALLOC_ONLY)

# Schemathesis against cagebindd on a free port (tests/schemathesis.sh):
# every check, 0 failures and no 5xx; under a minute on 2 cores.
schemathesis: $(SERVER)
	@bash tests/schemathesis.sh $(BUILD)

# The image of docker/Dockerfile, built without a Docker engine and its
# daemon run under chroot against tests/smoke.sh (scripts/docker-test.sh).
docker-test:
	@bash scripts/docker-test.sh

# The Blender add-on with the Python client package inside it
# (client/blender, client/python): install build/cagebind-blender.zip from
# Blender's preferences.
ADDON_ZIP := build/cagebind-blender.zip
.PHONY: blender-addon
blender-addon: $(ADDON_ZIP)
$(ADDON_ZIP): $(wildcard client/blender/cagebind_blender/*.py client/python/cagebind/*.py)
	@rm -rf build/blender-addon && mkdir -p build/blender-addon/cagebind_blender/cagebind
	$(Q)cp client/blender/cagebind_blender/*.py build/blender-addon/cagebind_blender/
	$(Q)cp client/python/cagebind/*.py build/blender-addon/cagebind_blender/cagebind/
	$(Q)rm -f $@ && cd build/blender-addon && /usr/bin/python3 -m zipfile -c ../$(notdir $@) cagebind_blender
	@echo "  ZIP     $@"

# The web viewer in headless Chromium (tests/browser/, Debian's chromium and
# python3-websocket from scripts/deps.sh --test) against a real daemon;
# screenshots under build/browser/. /usr/bin/python3: Debian's, with numpy.
PYTHON ?= /usr/bin/python3
browser: $(SERVER) $(CLIENT)
	@CB_BUILD=$(BUILD) $(PYTHON) -m pytest -q -p no:cacheprovider tests/browser/test_ui.py -s
# Regenerates the README's screenshot, docs/ui.png (the compare view).
ui-screenshot: $(SERVER) $(CLIENT)
	@CB_BUILD=$(BUILD) CB_UI_PNG=docs/ui.png $(PYTHON) -m pytest -q -p no:cacheprovider \
	  tests/browser/test_ui.py -s -k compare
	@echo "docs/ui.png: $$(stat -c %s docs/ui.png) bytes"

# One entry per C source, with the flags this Makefile compiles it with.
compile_commands.json: Makefile
	@$(MAKE) --no-print-directory -s print-compile-commands >$@.tmp && mv $@.tmp $@
	@echo "compile_commands.json: $$(grep -c '"file"' $@) entries"
print-compile-commands:
	@python3 scripts/compile-commands.py "$(CURDIR)" "$(CC) $(CPPFLAGS) $(CFLAGS)" \
	  $(LIB_SRC) $(CLIENT_SRC) $(SERVER_SRC) $(SUPPORT_SRC) $(TEST_SRC) $(BENCH_SRC) \
	  $(wildcard tests/alloc/*.c) lib/tools/embed.c lib/tools/embed_files.c

bench: all
	@bash bench/run.sh $(BUILD)

# A load bench, not a test (bench/load/loadtest.c): it starts $(SERVER) on
# a free loopback port and prints its table; LOADTEST_ENGINE=auto for OpenCL.
$(LOADTEST): $(BUILD)/bench/load/loadtest.o
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) $< -lcurl -o $@
loadtest: $(SERVER) $(LOADTEST)
	@$(LOADTEST) $(BUILD)

FUZZ_SRC := $(wildcard tests/fuzz/*.c)
FUZZ_BIN := $(FUZZ_SRC:tests/fuzz/%.c=build/fuzz/%)
fuzz: $(FUZZ_BIN)
build/fuzz/%: tests/fuzz/%.c $(LIB_SRC) $(BUILD)/gen/kernels.c
	@mkdir -p $(@D)
	clang $(CPPFLAGS) $(CSTD) -g -O1 -fsanitize=fuzzer,address,undefined \
	  $< $(LIB_SRC) $(BUILD)/gen/kernels.c $(LIBS_ENGINE) -o $@

# Man pages carry the release and the date of their source's last change
# (SOURCE_DATE_EPOCH when set, for reproducible builds).
$(BUILD)/man/%: docs/man/% lib/include/cagebind.h
	@mkdir -p $(@D)
	$(Q)sed -e 's/@VERSION@/$(VERSION)/g' -e "s/@DATE@/$$(date -u \
	  $(if $(SOURCE_DATE_EPOCH),-d @$(SOURCE_DATE_EPOCH),-r $<) +%Y-%m-%d)/g" $< >$@

# Installation. The kernels are compiled into the library (gen/kernels.c),
# so nothing but the files below is needed at run time.
PREFIX     ?= /usr/local
BINDIR     ?= $(PREFIX)/bin
LIBDIR     ?= $(PREFIX)/lib
INCLUDEDIR ?= $(PREFIX)/include
DATADIR    ?= $(PREFIX)/share/cagebind
MANDIR     ?= $(PREFIX)/share/man
PCDIR      ?= $(LIBDIR)/pkgconfig
INSTALL    ?= install
# docs/man/NAME.S goes to MANDIR/manS/NAME.S.
man_dest = $(MANDIR)/man$(subst .,,$(suffix $(1)))/$(notdir $(1))
MAN_DEST := $(foreach m,$(MAN_SRC),$(call man_dest,$(m)))
# pkg-config paths below the prefix are written relative to it.
pc_rel = $(patsubst $(PREFIX)/%,$${prefix}/%,$(1))

$(BUILD)/cagebind.pc: lib/cagebind.pc.in lib/include/cagebind.h Makefile
	@mkdir -p $(@D)
	$(Q)sed -e 's|@PREFIX@|$(PREFIX)|' -e 's|@LIBDIR@|$(call pc_rel,$(LIBDIR))|' \
	  -e 's|@INCLUDEDIR@|$(call pc_rel,$(INCLUDEDIR))|' -e 's|@VERSION@|$(VERSION)|' $< >$@
# The prefix is baked into the .pc file: make it again for every install.
.PHONY: $(BUILD)/cagebind.pc

INSTALLED := $(BINDIR)/cagebind $(BINDIR)/cagebindd $(INCLUDEDIR)/cagebind.h \
             $(LIBDIR)/libcagebind.a $(LIBDIR)/$(notdir $(LIBSO)) $(LIBDIR)/$(SONAME) \
             $(LIBDIR)/libcagebind.so $(PCDIR)/cagebind.pc $(DATADIR)/openapi.yaml \
             $(MAN_DEST)

install: $(LIBA) $(LIBSO) $(CLIENT) $(SERVER) $(MAN_PAGES) $(BUILD)/cagebind.pc
	$(INSTALL) -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(LIBDIR) $(DESTDIR)$(INCLUDEDIR) \
	  $(DESTDIR)$(PCDIR) $(DESTDIR)$(DATADIR) $(addprefix $(DESTDIR),$(sort $(dir $(MAN_DEST))))
	$(INSTALL) -m 755 $(CLIENT) $(SERVER) $(DESTDIR)$(BINDIR)/
	$(INSTALL) -m 644 lib/include/cagebind.h $(DESTDIR)$(INCLUDEDIR)/
	$(INSTALL) -m 644 $(LIBA) $(DESTDIR)$(LIBDIR)/
	$(INSTALL) -m 755 $(LIBSO) $(DESTDIR)$(LIBDIR)/
	ln -sf $(notdir $(LIBSO)) $(DESTDIR)$(LIBDIR)/$(SONAME)
	ln -sf $(SONAME) $(DESTDIR)$(LIBDIR)/libcagebind.so
	$(INSTALL) -m 644 $(BUILD)/cagebind.pc $(DESTDIR)$(PCDIR)/
	$(INSTALL) -m 644 docs/openapi.yaml $(DESTDIR)$(DATADIR)/
	for m in $(MAN_PAGES); do \
	  $(INSTALL) -m 644 $$m $(DESTDIR)$(MANDIR)/man$${m##*.}/ || exit 1; done

uninstall:
	rm -f $(addprefix $(DESTDIR),$(INSTALLED))
	rmdir $(DESTDIR)$(DATADIR) 2>/dev/null || true

clean:
	rm -rf build

-include $(shell find build -name '*.d' 2>/dev/null)
