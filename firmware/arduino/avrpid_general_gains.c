/* The general controller's pid_params_from_gains(), compiled by Arduino with the library. */
#include "pid_gains.c.inc"
