# avrpid with GNU Make and avr-gcc alone.
#
#   make                     build/pid_config.h from pid_config.toml (again whenever the TOML changes),
#                            then build/controller.elf from main.c, pid.c and pid_step_avr.S
#   make clean
#
# Variables: AVRPID_ROOT (the avrpid checkout, default ../..), CONFIG (the TOML), BUILD (the output
# folder), MCU and F_CPU (the part and its clock, as in the TOML's [target]), AVRPID (the generator;
# `python3 -m pip install .` in the avrpid checkout gives `avrpid`).

AVRPID_ROOT ?= ../..
CONFIG ?= pid_config.toml
BUILD ?= build
MCU ?= atmega328p
F_CPU ?= 16000000UL
AVRPID ?= avrpid

CC = avr-gcc
CPPFLAGS = -I$(AVRPID_ROOT)/firmware/include -I$(BUILD) -DF_CPU=$(F_CPU)
CFLAGS = -mmcu=$(MCU) -std=c99 -Os -Wall -Wextra -Wconversion -Werror -ffunction-sections -fdata-sections
LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections

LIBRARY = $(AVRPID_ROOT)/firmware/src
HEADER = $(BUILD)/pid_config.h
ELF = $(BUILD)/controller.elf
OBJECTS = $(BUILD)/main.o $(BUILD)/pid.o $(BUILD)/pid_step_avr.o
# Every object depends on the generated header and on every header and body of the library.
DEPENDS = $(HEADER) $(wildcard $(AVRPID_ROOT)/firmware/include/*.h $(LIBRARY)/*.h $(LIBRARY)/*.inc)

all: $(ELF)

# avrpid gen checks the whole TOML before it writes anything, so a bad one fails here (exit 2) and the
# previous header stays. It rewrites the header only when its text changes: the touch makes the
# header newer than the TOML either way, so the next make does not run it again.
$(HEADER): $(CONFIG) | $(BUILD)
	$(AVRPID) gen $(CONFIG) -o $@
	@touch $@

$(BUILD)/main.o: main.c $(DEPENDS)
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

$(BUILD)/pid.o: $(LIBRARY)/pid.c $(DEPENDS)
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

# The assembly kernel: pid_step() on AVR cores with MOVW; it assembles to nothing elsewhere.
$(BUILD)/pid_step_avr.o: $(LIBRARY)/pid_step_avr.S $(DEPENDS)
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

$(ELF): $(OBJECTS)
	$(CC) $(LDFLAGS) $(OBJECTS) -o $@
	avr-size $@

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)

.PHONY: all clean
