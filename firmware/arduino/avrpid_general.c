/*
 * The general controller's pid_init(), pid_step() and the rest, compiled by Arduino with the library:
 * pid.h finds the library's pid_config.h, which is the general controller's. The library is linked as
 * an archive (dot_a_linkage), so a sketch that compiles its own controller from a generated header
 * links none of this.
 */
#include "pid.c.inc"
