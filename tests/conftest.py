"""Session set-up shared by every test module."""

import signal

# A shell's background job runs with SIGINT ignored, and a child inherits an ignored
# signal across exec: the Ctrl-C tests' processes would then never see their SIGINT.
# Restoring Python's handler here lets every child start with the default one.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
