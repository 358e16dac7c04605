"""The command-line tools: argparse and ``main()`` only; the work is done by the library modules."""
