# C unit tests of the engine: `make -C tests/engine_c` (plain) or `make -C tests/engine_c asan`.
CC ?= cc
ENGINE := ../../fmu_src/engine
SRC := $(wildcard $(ENGINE)/*.c)
CFLAGS := -std=c11 -O2 -Wall -Wextra -Werror -ffp-contract=off -I$(ENGINE)
OUT ?= /tmp

.PHONY: test asan
test:
	$(CC) $(CFLAGS) test_engine.c $(SRC) -lm -o $(OUT)/ds_engine_test && $(OUT)/ds_engine_test
asan:
	$(CC) $(CFLAGS) -g -fsanitize=address,undefined -fno-sanitize-recover=all test_engine.c \
		$(SRC) -lm -o $(OUT)/ds_engine_test_asan && $(OUT)/ds_engine_test_asan
