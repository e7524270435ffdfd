import sys

from controller_runtime.cli import run

sys.exit(run())
