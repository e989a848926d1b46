"""One module per CLI sub-command.

Each module defines ``HELP`` (one line), ``configure(parser)`` (its arguments) and
``run(args) -> int`` (its exit code). Heavy imports (pymavlink, textual, matplotlib, rerun) go
inside ``run`` so that ``coaxgcs --help`` stays fast.
"""
