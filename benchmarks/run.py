"""The speed benchmark, one entry point: ``python benchmarks/run.py [--quick] [--json PATH] [--repeats N]``."""
import sys

from curvefield.bench import main

sys.exit(main(sys.argv[1:]))
