"""Exit codes of the ``quadii`` command (documented in docs/cli.md).

===== ==============================================================
code  meaning
===== ==============================================================
0     success
1     the run finished but failed (e.g. the simulated flight diverged)
2     bad command line, configuration or scenario file
3     link error (cannot open or lost the connection)
130   interrupted by the user (Ctrl-C) before anything was flying
===== ==============================================================
"""

OK = 0
RUN_FAILED = 1
BAD_INPUT = 2
LINK_ERROR = 3
INTERRUPTED = 130
