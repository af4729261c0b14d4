"""avrpid: code generator, reference model and tooling for the avrpid fixed-point PID."""

__version__ = "0.2.0"

#: Must equal PID_API_VERSION in firmware/include/pid.h; generated headers check it.
API_VERSION = 3
